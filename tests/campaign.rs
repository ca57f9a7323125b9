//! `rollplant test`: the shipped suites against the ECUs rollplant plays, in lockstep, and in
//! real time against the example python-can ECU (examples/ecu/active_bar.py) over udp_multicast.
//! - The built-in PID passes every case of hil-config/tests/active-bar.toml; the JUnit file
//!   parses with junitparser with the right counts; the HTML report has its table, a plot and a
//!   candump log per case.
//! - An ECU that sends nothing fails every active case, each with its failing metric named; the
//!   weak PID (no fail-safe on a lost ROLL_STATE) fails the ROLL_STATE-dropped case and passes
//!   the nominal ones. Exit status 1 both times.
//! - Lockstep runs give identical metrics run to run.
//! - Bad suite files are clear errors naming file, key and reason (exit status 2).
//! - The HTML report renders in a headless Chromium (a screenshot).
//! - In real time, the python-can ECU passes the shipped suite, and the metrics stay within the
//!   documented tolerances of the lockstep run.
//! - Against a plant in another process (`--plant external`, faults by FAULT_CTRL, metrics from
//!   the bus) the built-in PID passes the suite within the same tolerances; a plant started
//!   without `--allow-fault-injection` leaves a fault case incomplete, naming the flag.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn rollplant(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .current_dir(common::repo())
        .args(args)
        .output()
        .unwrap()
}

fn json_of(out: &Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "{e}: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rollplant-campaign-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

const SUITE: &str = "hil-config/tests/active-bar.toml";

fn verdicts(v: &serde_json::Value) -> Vec<(String, bool)> {
    v["cases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            (
                c["name"].as_str().unwrap().to_owned(),
                c["passed"].as_bool().unwrap(),
            )
        })
        .collect()
}

#[test]
fn the_builtin_pid_passes_the_shipped_suite_with_junit_and_html_reports() {
    let dir = scratch("pass");
    let junit = dir.join("out.xml");
    let report = dir.join("report");
    let out = rollplant(&[
        "test",
        SUITE,
        "--lockstep",
        "--ecu",
        "builtin-pid",
        "--junit",
        junit.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    println!("{text}");
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("11 passed, 0 failed"), "{text}");

    // A standard JUnit parser reads the counts.
    let check = r#"
import sys
from junitparser import JUnitXml
xml = JUnitXml.fromfile(sys.argv[1])
suites = list(xml)
assert len(suites) == 1, suites
s = suites[0]
print(s.name, s.tests, s.failures, s.errors, s.skipped)
cases = list(s)
assert s.tests == 11 and s.failures == 0 and s.errors == 0, (s.tests, s.failures)
assert len(cases) == 11 and all(c.is_passed for c in cases)
assert all(c.system_out and "ok" in c.system_out for c in cases)
"#;
    let py = Command::new(common::python())
        .args(["-c", check, junit.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        py.status.success(),
        "{}",
        String::from_utf8_lossy(&py.stderr)
    );
    println!("junitparser: {}", String::from_utf8_lossy(&py.stdout));

    let index = std::fs::read_to_string(report.join("index.html")).unwrap();
    assert!(index.contains("<table id=\"cases\">"));
    assert!(index.contains("11 passed, 0 failed"));
    for case in ["fig5-75-active", "roll-state-dropped", "steering-lost"] {
        assert!(
            index.contains(&format!("<img src=\"{case}.svg\"")),
            "{case}"
        );
        let svg = std::fs::read_to_string(report.join(format!("{case}.svg"))).unwrap();
        assert!(
            svg.contains("roll angle") && svg.contains("<polyline"),
            "{case}"
        );
        let log = std::fs::read_to_string(report.join(format!("{case}.log"))).unwrap();
        let records = rollplant::can::candump::read_log(log.as_bytes()).unwrap();
        assert!(records.len() > 3000, "{case}: {} frames", records.len());
    }
    // The fault window is shaded in the plot of a fault case (a filled rectangle).
    let svg = std::fs::read_to_string(report.join("roll-state-dropped.svg")).unwrap();
    assert!(svg.contains("<rect"), "no shaded fault window");
}

#[test]
fn a_silent_ecu_fails_every_active_case_with_the_metric_named() {
    let out = rollplant(&["test", SUITE, "--lockstep", "--ecu", "silent", "--json"]);
    assert_eq!(out.status.code(), Some(1));
    let v = json_of(&out);
    for c in v["cases"].as_array().unwrap() {
        let name = c["name"].as_str().unwrap();
        let passed = c["passed"].as_bool().unwrap();
        assert_eq!(passed, name.ends_with("passive"), "{name}");
        if !passed {
            let failing: Vec<&str> = c["checks"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|k| !k["passed"].as_bool().unwrap())
                .map(|k| k["metric"].as_str().unwrap())
                .collect();
            println!("{name}: fails {failing:?}");
            assert!(!failing.is_empty(), "{name}");
        }
    }
}

#[test]
fn the_weak_ecu_fails_the_lost_roll_state_case_and_passes_the_nominal_ones() {
    let out = rollplant(&["test", SUITE, "--lockstep", "--ecu", "weak-pid", "--json"]);
    assert_eq!(out.status.code(), Some(1));
    let v = json_of(&out);
    for (name, passed) in verdicts(&v) {
        let expected = name != "roll-state-dropped";
        assert_eq!(passed, expected, "{name}");
    }
    let dropped = v["cases"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == "roll-state-dropped")
        .unwrap();
    let failed: Vec<String> = dropped["checks"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|k| !k["passed"].as_bool().unwrap())
        .map(|k| format!("{} = {}", k["metric"], k["measured"]))
        .collect();
    println!("weak ECU, roll-state-dropped: {failed:?}");
    assert!(failed[0].contains("max_bar_torque_nm"), "{failed:?}");
}

#[test]
fn lockstep_campaigns_are_identical_run_to_run() {
    let metrics = || {
        let v = json_of(&rollplant(&["test", SUITE, "--lockstep", "--json"]));
        v["cases"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c["checks"].to_string())
            .collect::<Vec<_>>()
    };
    assert_eq!(metrics(), metrics());
}

fn bad_suite(name: &str, text: &str) -> String {
    let dir = scratch(name);
    let path = dir.join("suite.toml");
    std::fs::write(&path, text).unwrap();
    let out = rollplant(&["test", path.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2), "{name}");
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(err.contains(&path.display().to_string()), "{err}");
    err
}

const CASE: &str = "name = \"s\"\n[[case]]\nname = \"a\"\nmaneuver = \"paper-fig5\"\nbar = \"active\"\nduration_s = 2.0\n";

#[test]
fn bad_suites_name_file_key_and_reason() {
    let err = bad_suite(
        "metric",
        &format!("{CASE}[[case.expect]]\nmetric = \"max_rol_deg\"\nmax = 1\n"),
    );
    assert!(
        err.contains("case[0].expect[0].metric") && err.contains("not a metric"),
        "{err}"
    );
    let err = bad_suite(
        "relative",
        &format!(
            "{CASE}[[case.expect]]\nmetric = \"max_roll_deg\"\nbelow_case = \"nope\"\nby_percent = 10\n"
        ),
    );
    assert!(
        err.contains("below_case") && err.contains("`nope` is not a case"),
        "{err}"
    );
    let err = bad_suite(
        "window",
        &format!("{CASE}[[case.fault]]\nkind = \"bus_off\"\nfrom_s = 1.5\nto_s = 2.5\n"),
    );
    assert!(
        err.contains("case[0].fault[0].from_s") && err.contains("not inside the run"),
        "{err}"
    );
    let err = bad_suite(
        "message",
        &format!(
            "{CASE}[[case.fault]]\nkind = \"drop\"\nmessage = \"STEER_CMD\"\nfrom_s = 0.5\nto_s = 1\n"
        ),
    );
    assert!(err.contains("not a message the plant sends"), "{err}");
    let err = bad_suite("key", &format!("{CASE}colour = \"red\"\n"));
    assert!(err.contains("colour"), "{err}");
    assert!(Path::new(SUITE).is_relative());
}

#[test]
fn the_python_ecu_passes_the_suite_in_real_time_over_udp_multicast() {
    if !common::netns::enter("the_python_ecu_passes_the_suite_in_real_time_over_udp_multicast") {
        return;
    }
    let dir = scratch("python");
    let ecu = format!("{} examples/ecu/active_bar.py", common::python().display());
    let out = rollplant(&[
        "test",
        SUITE,
        "--interface",
        "udp_multicast",
        "--channel",
        "239.74.163.2",
        "--ecu-cmd",
        &ecu,
        "--no-fifo",
        "--no-mlock",
        "--no-affinity",
        "--no-dma-latency",
        "--report",
        dir.to_str().unwrap(),
        "--json",
    ]);
    let v = json_of(&out);
    let ecu_output = v["ecu_output"].as_str().unwrap_or("");
    println!("ECU output:\n{ecu_output}");
    for c in v["cases"].as_array().unwrap() {
        for k in c["checks"].as_array().unwrap() {
            println!(
                "{} {}: {} = {} ({})",
                if k["passed"].as_bool().unwrap() {
                    "ok  "
                } else {
                    "FAIL"
                },
                c["name"],
                k["metric"],
                k["measured"],
                k["limit"]
            );
        }
    }
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        ecu_output.contains("ABAR_CMD sent"),
        "the ECU stopped cleanly: {ecu_output}"
    );
    // Against the lockstep run of the built-in PID (the same law): the real-time metrics stay
    // within the tolerances the README documents.
    assert_max_roll_as_in_lockstep(&v, "in real time");
}

/// The max roll of the passive and active fig5 cases in `v` is the lockstep run's within the
/// documented tolerances: RollAngle's 0.005 deg steps, plus the PID's timing for the active ones.
fn assert_max_roll_as_in_lockstep(v: &serde_json::Value, how: &str) {
    let lockstep = json_of(&rollplant(&["test", SUITE, "--lockstep", "--json"]));
    let max_roll = |v: &serde_json::Value, case: &str| {
        v["cases"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["name"] == case)
            .and_then(|c| {
                c["checks"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .find(|k| k["metric"] == "max_roll_deg")
            })
            .map(|k| k["measured"].as_f64().unwrap())
            .unwrap()
    };
    for case in ["fig5-75-passive", "fig5-60-active", "fig5-75-active"] {
        let (rt, ls) = (max_roll(v, case), max_roll(&lockstep, case));
        println!("{case}: max roll {rt:.3} deg {how}, {ls:.3} deg in lockstep");
        let tolerance = if case.ends_with("passive") {
            0.01
        } else {
            0.15
        };
        assert!((rt - ls).abs() <= tolerance, "{case}: {rt} vs {ls} deg");
    }
}

/// The HTML report opens in a headless Chromium and renders its table and plots: the screenshot
/// is a 1280x2400 PNG of far more than a blank page or the table alone. Measured once: a page
/// with only a heading 14.7 kB, this report without its images 76 kB, with them 463 kB.
#[test]
fn the_html_report_renders_in_headless_chromium() {
    let dir = scratch("chromium");
    let out = rollplant(&[
        "test",
        "hil-config/tests/smoke.toml",
        "--lockstep",
        "--report",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0));
    let png = dir.join("index.png");
    let shot = Command::new("chromium")
        .args([
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--window-size=1280,2400",
        ])
        .arg(format!("--screenshot={}", png.display()))
        .arg(format!("file://{}", dir.join("index.html").display()))
        .output()
        .unwrap_or_else(|e| {
            panic!("cannot run chromium ({e}): scripts/install-deps.sh --test installs it")
        });
    assert!(
        shot.status.success(),
        "{}",
        String::from_utf8_lossy(&shot.stderr)
    );
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    let be = |k: usize| u32::from_be_bytes(bytes[k..k + 4].try_into().unwrap());
    assert_eq!((be(16), be(20)), (1280, 2400), "width and height in IHDR");
    println!("screenshot {}: {} bytes", png.display(), bytes.len());
    assert!(
        bytes.len() > 200_000,
        "{} bytes: the page looks empty",
        bytes.len()
    );
}

/// `--plant external`: the suite against a `rollplant run` in another process, the faults sent
/// as FAULT_CTRL and the metrics read from the bus. With `--allow-fault-injection` the built-in
/// PID passes every case and the max roll matches lockstep within the real-time tolerances;
/// without it, a fault case is incomplete, naming the flag.
#[test]
fn the_suite_runs_against_a_plant_in_another_process() {
    if !common::netns::enter("the_suite_runs_against_a_plant_in_another_process") {
        return;
    }
    const GROUP: &str = "239.74.163.11";
    let no_rt = [
        "--no-fifo",
        "--no-mlock",
        "--no-affinity",
        "--no-dma-latency",
    ];
    let start_plant = |allow: bool| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_rollplant"));
        c.current_dir(common::repo())
            .args([
                "run",
                "--interface",
                "udp_multicast",
                "--channel",
                GROUP,
                "--json",
            ])
            .args(no_rt)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped());
        if allow {
            c.arg("--allow-fault-injection");
        }
        let p = c.spawn().expect("start rollplant run");
        std::thread::sleep(std::time::Duration::from_millis(300));
        p
    };
    let test = |only: Option<&str>| {
        let mut args = vec![
            "test",
            SUITE,
            "--plant",
            "external",
            "--interface",
            "udp_multicast",
            "--channel",
            GROUP,
            "--json",
        ];
        args.extend(no_rt);
        if let Some(o) = only {
            args.extend(["--only", o]);
        }
        rollplant(&args)
    };

    let plant = start_plant(true);
    let out = test(None);
    let plant = common::stop_like_ctrl_c(plant);
    let v = json_of(&out);
    for c in v["cases"].as_array().unwrap() {
        for k in c["checks"].as_array().unwrap() {
            println!(
                "{} {}: {} = {}",
                c["name"], k["metric"], k["measured"], k["limit"]
            );
        }
    }
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&plant.stdout).unwrap();
    // Per case every slot cleared, then two frames per fault (five fault cases, one each).
    let cases = v["cases"].as_array().unwrap().len() as u64;
    assert_eq!(summary["fault_ctrl"]["applied"], 8 * cases + 2 * 5);
    assert_eq!(summary["fault_ctrl"]["invalid"], 0);

    assert_max_roll_as_in_lockstep(&v, "from the bus");

    let plant = start_plant(false);
    let out = test(Some("roll-angle-biased"));
    let plant = common::stop_like_ctrl_c(plant);
    let v = json_of(&out);
    assert_eq!(out.status.code(), Some(1));
    let case = &v["cases"][0];
    assert_eq!(case["name"], "roll-angle-biased");
    assert!(
        case["incomplete"]
            .as_str()
            .unwrap_or("")
            .contains("--allow-fault-injection"),
        "{case}"
    );
    let summary: serde_json::Value = serde_json::from_slice(&plant.stdout).unwrap();
    // Every slot cleared per case run (the case it is measured against runs too), and its
    // fault's two frames: all refused.
    let refused = summary["fault_ctrl"]["refused"].as_u64().unwrap();
    assert!(
        refused >= 8 + 2 && (refused - 2).is_multiple_of(8),
        "{refused} refused"
    );
    assert_eq!(summary["fault_ctrl"]["applied"], 0);
}

/// A real-time campaign watched live: a Foxglove viewer connected before the suite gets the
/// first case's /vehicle/state at 100 Hz (the server closes at the case's end; a viewer
/// reconnects), and `--mcap FILE` leaves one MCAP per case.
#[test]
fn a_real_time_campaign_is_served_to_foxglove_and_recorded_per_case() {
    let dir = scratch("live");
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let addr = format!("127.0.0.1:{port}");
    let mut viewer = Command::new(common::python())
        .arg(common::repo().join("tests/python/foxglove_client.py"))
        .args([&format!("ws://{addr}"), "30", "/vehicle/state=1"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn the python viewer");
    let mut stderr = std::io::BufReader::new(viewer.stderr.take().unwrap());
    let mut line = String::new();
    std::io::BufRead::read_line(&mut stderr, &mut line).unwrap();
    assert_eq!(line.trim(), "ready", "the viewer did not start");
    let mcap = dir.join("run.mcap");
    let out = rollplant(&[
        "test",
        "hil-config/tests/smoke.toml",
        "--foxglove",
        &addr,
        "--mcap",
        mcap.to_str().unwrap(),
        "--no-fifo",
        "--no-mlock",
        "--no-affinity",
        "--no-dma-latency",
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let seen = viewer.wait_with_output().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&seen.stdout).expect("viewer JSON");
    let states = v["messages"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|m| m[0] == 1)
        .count();
    println!("the viewer got {states} /vehicle/state messages of the first case");
    // 100 Hz over the 2.5 s case (plus the driver's reset phase before it).
    assert!(states >= 240, "{states} /vehicle/state messages");
    for case in ["fig5-75-passive", "fig5-75-active-roll-dropped"] {
        let file = dir.join(format!("run-{case}.mcap"));
        let bytes = std::fs::read(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        assert!(
            bytes.starts_with(b"\x89MCAP0\r\n"),
            "{} is no MCAP",
            file.display()
        );
        assert!(
            bytes.len() > 100_000,
            "{}: {} bytes",
            file.display(),
            bytes.len()
        );
    }
}
