//! Varied cases (`[case.vary]`) in lockstep: variant names, grid sizes, samples, the suite's
//! errors on a bad vary, relative bounds per variant, `--jobs` against `--jobs 1`, JUnit.

mod common;

use common::{json_of, rollplant};
use std::path::{Path, PathBuf};

use rollplant::bus::BusProfile;
use rollplant::campaign::suite::{Suite, SuiteError, load_suite, parse_suite};
use rollplant::campaign::vary::Setting;

const SWEEP: &str = "hil-config/tests/sweep.toml";
const DT: f64 = 0.001;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn sweep() -> Suite {
    load_suite(&repo().join(SWEEP), &BusProfile::embedded().unwrap(), DT).unwrap()
}

fn parse(text: &str) -> Result<Suite, SuiteError> {
    parse_suite(
        text,
        "vary.toml",
        Some(Path::new(".")),
        &BusProfile::embedded().unwrap(),
        DT,
    )
}

fn number(s: &Setting) -> f64 {
    match s {
        Setting::Number(x) => *x,
        Setting::Text(t) => panic!("{t} is not a number"),
    }
}

#[test]
fn grid_variants_are_the_product_with_stable_unique_names() {
    let suite = sweep();
    let of = |base: &str| {
        suite
            .cases
            .iter()
            .filter(|c| c.variant.as_ref().is_some_and(|v| v.of == base))
            .collect::<Vec<_>>()
    };
    let grid = of("fig5-grid-active");
    assert_eq!(grid.len(), 4 * 3);
    assert_eq!(of("fig5-mc-active").len(), 200);
    assert_eq!(suite.cases.len(), 2 * 12 + 2 * 200);
    let mut names: Vec<&str> = suite.cases.iter().map(|c| c.name.as_str()).collect();
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), suite.cases.len(), "names are unique");
    // Row-major, in the keys' sorted order; the values set on the case itself.
    assert_eq!(
        grid[0].name,
        "fig5-grid-active[speed_kmh=50,vehicle.body.sprung_mass_kg=1500]"
    );
    let c = grid
        .iter()
        .find(|c| c.name == "fig5-grid-active[speed_kmh=60,vehicle.body.sprung_mass_kg=2200]")
        .expect("the variant by its name");
    assert_eq!(c.speed_kmh, 60.0);
    assert_eq!(c.vehicle.len(), 1);
    assert_eq!(c.vehicle[0].0.key, "body.sprung_mass_kg");
    assert_eq!(c.vehicle[0].1, 2200.0);
    assert_eq!(c.variant.as_ref().unwrap().index, 5);
    assert_eq!(of("fig5-mc-active")[17].name, "fig5-mc-active#17");
}

#[test]
fn samples_are_deterministic_and_inside_the_keys_ranges() {
    let values = |s: &Suite| {
        s.cases
            .iter()
            .filter_map(|c| c.variant.clone())
            .filter(|v| v.of == "fig5-mc-active")
            .map(|v| v.values)
            .collect::<Vec<_>>()
    };
    let (a, b) = (values(&sweep()), values(&sweep()));
    assert_eq!(a, b);
    // The same on every machine: ChaCha8 from the seed (pinned values, 6 significant digits).
    let first: Vec<(String, f64)> = a[0].iter().map(|(k, v)| (k.clone(), number(v))).collect();
    assert_eq!(
        first,
        [
            ("vehicle.active_bar.time_constant_s".to_owned(), 0.0388798),
            ("vehicle.body.cg_to_roll_axis_m".to_owned(), 0.549644),
            ("vehicle.body.sprung_mass_kg".to_owned(), 1997.12),
            ("vehicle.tire.lateral_a[1]".to_owned(), 925.519),
        ]
    );
    for v in &a {
        let x = |k: &str| number(&v.iter().find(|(n, _)| n == k).unwrap().1);
        assert!((1500.0..=2200.0).contains(&x("vehicle.body.sprung_mass_kg")));
        assert!((0.01..=0.05).contains(&x("vehicle.active_bar.time_constant_s")));
    }
    // A wide normal is clipped to the vehicle file's range [0.002, 1] s, and reaches it.
    let suite = parse(
        "name = \"s\"\n[[case]]\nname = \"a\"\nmaneuver = \"paper-fig5\"\nbar = \"active\"\n\
         duration_s = 1.0\nexpect = []\n[case.vary]\nsamples = 300\nseed = 1\n\
         \"vehicle.active_bar.time_constant_s\" = { normal = [0.02, 0.5] }\n",
    )
    .unwrap();
    let taus: Vec<f64> = suite.cases.iter().map(|c| c.vehicle[0].1).collect();
    assert_eq!(taus.len(), 300);
    assert!(taus.iter().all(|t| (0.002..=1.0).contains(t)), "{taus:?}");
    assert!(taus.contains(&0.002) && taus.contains(&1.0), "{taus:?}");
    let other_seed = parse(
        "name = \"s\"\n[[case]]\nname = \"a\"\nmaneuver = \"paper-fig5\"\nbar = \"active\"\n\
         duration_s = 1.0\nexpect = []\n[case.vary]\nsamples = 300\nseed = 2\n\
         \"vehicle.active_bar.time_constant_s\" = { normal = [0.02, 0.5] }\n",
    )
    .unwrap();
    assert_ne!(other_seed.cases[0].vehicle[0].1, taus[0]);
}

const CASE: &str = "name = \"s\"\n[[case]]\nname = \"a\"\nmaneuver = \"paper-fig5\"\nbar = \"active\"\nduration_s = 2.0\nexpect = []\n";

fn refused(vary: &str) -> SuiteError {
    parse(&format!("{CASE}{vary}")).expect_err(vary)
}

#[test]
fn a_bad_vary_is_refused_with_file_key_and_reason() {
    let e = refused("[case.vary]\n\"vehicle.body.no_such_kg\" = [1, 2]\n");
    assert_eq!(
        (e.file.as_str(), e.key.as_str()),
        ("vary.toml", "case[0].vary.vehicle.body.no_such_kg")
    );
    assert!(e.reason.contains("not a number of the vehicle file"), "{e}");
    let e = refused("[case.vary]\n\"vehicle.body.sprung_mass_kg\" = [1650, 20]\n");
    assert_eq!(e.key, "case[0].vary.vehicle.body.sprung_mass_kg");
    assert!(
        e.reason.contains("a[vehicle.body.sprung_mass_kg=20]")
            && e.reason.contains("outside [100, 50000]"),
        "{e}"
    );
    let e = refused("[case.vary]\nspeed_kmh = [60, 500]\n");
    assert!(
        e.key == "case[0].vary.speed_kmh" && e.reason.contains("500"),
        "{e}"
    );
    let e = refused("[case.vary]\ncolour = [1]\n");
    assert!(
        e.key == "case[0].vary.colour" && e.reason.contains("not a key"),
        "{e}"
    );
    let e = refused(
        "[case.vary]\nsamples = 10\n\"vehicle.body.sprung_mass_kg\" = { uniform = [1, 2] }\n",
    );
    assert!(e.key == "case[0].vary.seed", "{e}");
    let e = refused("[case.vary]\nfault.0.from_s = [0.5]\n");
    assert!(e.reason.contains("the case has 0 faults"), "{e}");
    // 11^5 = 161,051 variants.
    let list = "[1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]";
    let e = refused(&format!(
        "[case.vary]\nseed = {list}\n\"vehicle.body.roll_inertia_kgm2\" = {list}\n\
         \"vehicle.body.yaw_inertia_kgm2\" = {list}\n\"vehicle.body.pitch_inertia_kgm2\" = \
         {list}\n\"vehicle.front.damper_nspm\" = {list}\n"
    ));
    assert!(
        e.key == "case[0].vary" && e.reason.contains("more than 100000"),
        "{e}"
    );
    // Measured against a varied case, a case must be varied the same way.
    let e = parse(&format!(
        "{CASE}[case.vary]\nspeed_kmh = [50, 60]\n[[case]]\nname = \"b\"\nmaneuver = \
         \"paper-fig5\"\nbar = \"active\"\nduration_s = 2.0\n[case.vary]\nspeed_kmh = [50, 70]\n\
         [[case.expect]]\nmetric = \"max_roll_deg\"\nbelow_case = \"a\"\nby_percent = 10\n"
    ))
    .unwrap_err();
    assert_eq!(e.key, "case[1].expect[0].below_case", "{e}");
}

/// The JSON of the sweep, wall times removed (they differ run to run).
fn sweep_json(jobs: &str, junit: Option<&Path>) -> serde_json::Value {
    let mut args = vec!["test", SWEEP, "--lockstep", "--json", "--jobs", jobs];
    if let Some(j) = junit {
        args.extend(["--junit", j.to_str().unwrap()]);
    }
    let out = rollplant(&args);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut v = json_of(&out);
    fn strip(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Object(m) => {
                m.remove("wall_s");
                m.values_mut().for_each(strip);
            }
            serde_json::Value::Array(a) => a.iter_mut().for_each(strip),
            _ => {}
        }
    }
    strip(&mut v);
    v
}

#[test]
fn the_sweep_gives_the_same_results_on_two_jobs_and_resolves_bounds_per_variant() {
    let dir = std::env::temp_dir().join(format!("rollplant-vary-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let junit = dir.join("sweep.xml");
    let one = sweep_json("1", Some(&junit));
    let two = sweep_json("2", None);
    assert_eq!(one, two, "--jobs 2 gives what --jobs 1 gives");
    let cases = one["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 424);
    // Each active grid variant against the passive variant with the same values: 12 bounds, as
    // many reference values.
    let mut limits = Vec::new();
    for c in cases
        .iter()
        .filter(|c| c["variant"]["of"] == "fig5-grid-active")
    {
        let name = c["name"].as_str().unwrap();
        let suffix = &name["fig5-grid-active".len()..];
        let limit = c["checks"][0]["limit"].as_str().unwrap();
        assert!(
            limit.contains(&format!("of fig5-grid-passive{suffix} (")),
            "{name}: {limit}"
        );
        limits.push(c["checks"][0]["max"].as_f64().unwrap());
    }
    assert_eq!(limits.len(), 12);
    limits.sort_by(f64::total_cmp);
    limits.dedup();
    assert_eq!(limits.len(), 12, "every variant has a bound of its own");
    // The summaries: one per varied case, the pass rate its variants' verdicts.
    let varied = one["varied"].as_array().unwrap();
    assert_eq!(varied.len(), 4);
    for s in varied {
        let of = s["case"].as_str().unwrap();
        let mine: Vec<_> = cases.iter().filter(|c| c["variant"]["of"] == of).collect();
        let passed = mine.iter().filter(|c| c["passed"] == true).count();
        assert_eq!(s["variants"].as_u64(), Some(mine.len() as u64));
        assert_eq!(s["passed"].as_u64(), Some(passed as u64));
        let worst = s["worst"]["name"].as_str().unwrap();
        assert!(mine.iter().any(|c| c["name"] == worst), "{worst}");
    }
    // JUnit: one testcase per variant, by its name.
    let xml = std::fs::read_to_string(&junit).unwrap();
    assert_eq!(xml.matches("<testcase ").count(), 424);
    assert!(
        xml.contains("name=\"fig5-grid-active[speed_kmh=90,vehicle.body.sprung_mass_kg=2200]\"")
    );
    assert!(xml.contains("name=\"fig5-mc-active#199\""));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn jobs_without_lockstep_is_refused() {
    let out = rollplant(&["test", SWEEP, "--jobs", "2"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--lockstep"));
}

/// The shipped 1,000-variant Monte Carlo (`hil-config/tests/monte-carlo.toml`) in lockstep: 500
/// cars each with the passive and the active bar. The passive runs all pass (no rollover); of
/// the active ones some fail, and only on the 5 deg comfort bound, never on the relative bound,
/// the wheel load or a fault; the failing region is the heavy, high, fast corner of the space:
/// the failing cars are on average heavier, with a higher CG and faster than the passing ones.
#[test]
fn the_monte_carlo_suite_shows_its_pass_rate_and_where_the_ecu_runs_out_of_authority() {
    let dir = std::env::temp_dir().join(format!("rollplant-mc-{}", std::process::id()));
    let report = dir.join("report");
    let out = rollplant(&[
        "test",
        "hil-config/tests/monte-carlo.toml",
        "--lockstep",
        "--jobs",
        "2",
        "--json",
        "--report",
        report.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1), "some active variants fail");
    let v = json_of(&out);
    let cases = v["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 1000);
    let varied = v["varied"].as_array().unwrap();
    let rate = |name: &str| {
        let r = varied.iter().find(|r| r["case"] == name).unwrap();
        r["pass_rate"].as_f64().unwrap()
    };
    assert_eq!(rate("fig5-mc-passive"), 1.0);
    let active = rate("fig5-mc-active");
    assert!(0.5 < active && active < 1.0, "active pass rate {active}");
    println!("active pass rate {:.1} %", active * 100.0);
    let value = |case: &serde_json::Value, key: &str| {
        case["variant"]["values"]
            .as_array()
            .unwrap()
            .iter()
            .find(|kv| kv[0] == key)
            .unwrap()[1]
            .as_f64()
            .unwrap()
    };
    let (failed, passed): (Vec<_>, Vec<_>) = cases
        .iter()
        .filter(|c| c["variant"]["of"] == "fig5-mc-active")
        .partition(|c| c["passed"] == false);
    for c in &failed {
        let failing: Vec<_> = c["checks"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|k| k["passed"] == false)
            .map(|k| (k["metric"].as_str().unwrap(), k["limit"].as_str().unwrap()))
            .collect();
        assert_eq!(failing, [("max_roll_deg", "<= 5")], "{}", c["name"]);
    }
    let mean = |cs: &[&serde_json::Value], key: &str| {
        cs.iter().map(|c| value(c, key)).sum::<f64>() / cs.len() as f64
    };
    for key in [
        "vehicle.body.sprung_mass_kg",
        "vehicle.body.cg_to_roll_axis_m",
        "speed_kmh",
    ] {
        let (f, p) = (mean(&failed, key), mean(&passed, key));
        println!("{key}: failing {f:.4}, passing {p:.4}");
        assert!(f > p, "{key}: failing {f} against passing {p}");
    }
    the_report_shows_the_spread_and_the_failing_region(&v, &report, &failed, &passed);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The Monte Carlo's results as the JSON and the HTML report give them: each metric's spread
/// over the active variants (its quantiles those of the variants' own values), the max roll
/// against each of the five keys with every variant a point and the failing ones marked, a
/// section and a plot for each failing variant and none for one that passed.
fn the_report_shows_the_spread_and_the_failing_region(
    v: &serde_json::Value,
    report: &Path,
    failed: &[&serde_json::Value],
    passed: &[&serde_json::Value],
) {
    let summary = v["varied"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["case"] == "fig5-mc-active")
        .unwrap();
    assert_eq!(summary["worst"]["metric"], "max_roll_deg");
    let spreads = summary["spreads"].as_array().unwrap();
    let metrics: Vec<&str> = spreads
        .iter()
        .map(|s| s["metric"].as_str().unwrap())
        .collect();
    assert_eq!(metrics, ["max_roll_deg", "min_wheel_load_n"]);
    let roll = &spreads[0];
    let mut xs: Vec<f64> = failed
        .iter()
        .chain(passed)
        .map(|c| c["checks"][0]["measured"].as_f64().unwrap())
        .collect();
    xs.sort_by(f64::total_cmp);
    // numpy's default quantile, computed here from the variants' values.
    let q = |p: f64| {
        let h = (xs.len() - 1) as f64 * p;
        let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
        xs[lo] + (h - lo as f64) * (xs[hi] - xs[lo])
    };
    assert_eq!(roll["measured"].as_u64(), Some(500));
    assert_eq!(roll["failed"].as_u64(), Some(failed.len() as u64));
    for (field, want) in [
        ("min", xs[0]),
        ("p5", q(0.05)),
        ("median", q(0.5)),
        ("p95", q(0.95)),
        ("max", xs[499]),
    ] {
        assert_eq!(roll[field].as_f64(), Some(want), "{field}");
    }
    println!(
        "max_roll_deg over the active cars: median {:.3}, 95 % {:.3}, max {:.3} deg",
        q(0.5),
        q(0.95),
        xs[499]
    );
    common::report::assert_report_links_its_files(report);
    common::report::assert_report_anchors_resolve(report);
    let index = std::fs::read_to_string(report.join("index.html")).unwrap();
    assert!(index.contains("id=\"spread-fig5-mc-active\""));
    let points = common::report::plotted_runs(&report.join("fig5-mc-active.max_roll_deg.svg"));
    assert_eq!(
        points.len(),
        5 * 500,
        "every variant against each of the 5 keys"
    );
    for c in failed.iter().chain(passed) {
        let name = c["name"].as_str().unwrap();
        let marked: Vec<bool> = points
            .iter()
            .filter(|(_, title)| title.split(':').next() == Some(name))
            .map(|(fail, _)| *fail)
            .collect();
        let fails = c["passed"] == false;
        assert_eq!(marked, [fails; 5], "{name}");
        // Only a failing variant's trace is kept and plotted.
        let plot = report.join(format!("{}.svg", name.replace('#', "_")));
        assert_eq!(plot.is_file(), fails, "{}", plot.display());
    }
}

/// `maneuver.scale` multiplies the steering rule: a grid over it steers the same Figure 5
/// manoeuvre half as far and as far again, and the car's lateral acceleration and roll follow
/// in order; a scale that would steer past the command's +-40 deg is refused.
#[test]
fn the_manoeuvre_scale_sizes_the_steering_and_is_held_to_the_command_range() {
    let dir = std::env::temp_dir().join(format!("rollplant-scale-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let suite = dir.join("scale.toml");
    std::fs::write(
        &suite,
        "name = \"scale\"\n[[case]]\nname = \"fig5\"\nmaneuver = \"paper-fig5\"\nbar = \
         \"passive\"\nspeed_kmh = 60\nduration_s = 3.0\n[case.vary]\nmaneuver.scale = [0.25, \
         0.5, 1.0]\n[[case.expect]]\nmetric = \"max_lateral_accel_mps2\"\nmin = 0\n\
         [[case.expect]]\nmetric = \"max_roll_deg\"\nmin = 0\n",
    )
    .unwrap();
    let out = rollplant(&["test", suite.to_str().unwrap(), "--lockstep", "--json"]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = json_of(&out);
    let cases = v["cases"].as_array().unwrap();
    let names: Vec<&str> = cases.iter().map(|c| c["name"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        [
            "fig5[maneuver.scale=0.25]",
            "fig5[maneuver.scale=0.5]",
            "fig5[maneuver.scale=1]"
        ]
    );
    let measured = |k: usize, c: &serde_json::Value| c["checks"][k]["measured"].as_f64().unwrap();
    let accel: Vec<f64> = cases.iter().map(|c| measured(0, c)).collect();
    let roll: Vec<f64> = cases.iter().map(|c| measured(1, c)).collect();
    println!("lateral acceleration {accel:?} m/s2, roll {roll:?} deg at scales 0.25, 0.5, 1");
    assert!(accel[0] < accel[1] && accel[1] < accel[2], "{accel:?}");
    assert!(roll[0] < roll[1] && roll[1] < roll[2], "{roll:?}");
    // Small steering is the tyres' linear range: half the steering, half the acceleration.
    let linear = accel[1] / accel[0];
    assert!((1.8..2.2).contains(&linear), "0.5 against 0.25: {linear}");
    // The Figure 5 rule peaks at its largest angle; 40 deg over it is the largest scale.
    let e = refused("[case.vary]\nmaneuver.scale = [1, 1000]\n");
    assert_eq!(e.key, "case[0].vary.maneuver.scale", "{e}");
    assert!(e.reason.contains("outside [-"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
