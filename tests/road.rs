//! The road under the wheels: the road input r_ij reaches each tire a wheelbase apart, the
//! bar couples a one-sided bump into the other wheel, the road can drop away from a wheel, its
//! friction limits the tires, and a flat road changes no bit of a run.

use rollplant::config::load_road;
use rollplant::maneuver::{self, SteeringRule};
use rollplant::model::{BarMode, Vehicle, VehicleParams};
use rollplant::road::{RoadSpec, RoadTable};
use rollplant::sim::{Sample, SimSettings, simulate};
use std::sync::Arc;

fn road(text: &str) -> Arc<RoadTable> {
    Arc::new(
        RoadSpec::parse(text)
            .unwrap()
            .build(&|_| Err("no files here".into()))
            .unwrap(),
    )
}

fn shipped(name: &str) -> Arc<RoadTable> {
    let path = format!("{}/hil-config/roads/{name}", env!("CARGO_MANIFEST_DIR"));
    load_road(&path).unwrap().table
}

fn run(vehicle: &Vehicle, rule: &str, bar: BarMode, speed_kmh: f64, duration: f64) -> Vec<Sample> {
    let rule: SteeringRule = maneuver::named(rule).unwrap();
    let s = SimSettings {
        speed: speed_kmh / 3.6,
        bar_mode: bar,
        hold_speed: true,
        dt: 1e-3,
        duration,
    };
    simulate(vehicle, &rule, &s).unwrap().0
}

fn paper() -> Vehicle {
    Vehicle::new(VehicleParams::paper())
}

#[test]
fn a_flat_road_changes_no_bit_even_where_the_table_is_read() {
    let flat = run(&paper(), "paper-fig5", BarMode::Passive, 75.0, 10.0);
    // The shipped flat road is recognised as no road at all.
    let on_flat_file = paper().with_road(shipped("flat.toml"));
    assert!(on_flat_file.road().is_none());
    // A road that is flat and dry for 5 km, then has a bump: the model reads the table at
    // every stage, and every bit of the Figure 5 run (210 m) must stay as on no road.
    let far_bump = road(
        "sample_m = 0.1\n[[section]]\nsurface = \"flat\"\nlength_m = 5000.0\n\
         [[section]]\nsurface = \"bump\"\nlength_m = 1.0\nheight_m = 0.05\n",
    );
    let v = paper().with_road(far_bump);
    assert!(v.road().is_some());
    let on_road = run(&v, "paper-fig5", BarMode::Passive, 75.0, 10.0);
    assert_eq!(flat.len(), on_road.len());
    for (a, b) in flat.iter().zip(&on_road) {
        assert_eq!(a, b, "the run differs at t = {} s", a.time);
    }
    let last = on_road.last().unwrap().out;
    // The distance is the integral of the speed: about 75 km/h for 10 s.
    assert!(
        (last.distance - 75.0 / 3.6 * 10.0).abs() < 0.5,
        "distance {} m after 10 s at 75 km/h",
        last.distance
    );
}

/// The lag, in samples, at which `b` best matches `a` delayed (the peak of their
/// cross-correlation over lags 0..max_lag).
fn peak_lag(a: &[f64], b: &[f64], max_lag: usize) -> usize {
    let n = a.len() - max_lag;
    (0..max_lag)
        .max_by(|&x, &y| {
            let c = |lag: usize| (0..n).map(|i| a[i] * b[i + lag]).sum::<f64>();
            c(x).total_cmp(&c(y))
        })
        .unwrap()
}

#[test]
fn the_rear_wheels_meet_the_road_a_wheelbase_after_the_front_wheels() {
    let v = paper().with_road(shipped("iso-c.toml"));
    let samples = run(&v, "straight", BarMode::Passive, 72.0, 12.0);
    let b = &v.params().body;
    let wheelbase = b.cg_to_front_axle_m + b.cg_to_rear_axle_m;
    // Past the 20 m flat lead-in and its fade-in.
    let rough: Vec<&Sample> = samples.iter().filter(|s| s.out.distance > 40.0).collect();
    let speed = rough.iter().map(|s| s.out.speed).sum::<f64>() / rough.len() as f64;
    let expected = wheelbase / speed / 1e-3;
    for (front, rear) in [(0, 2), (1, 3)] {
        let f: Vec<f64> = rough.iter().map(|s| s.out.road_height[front]).collect();
        let r: Vec<f64> = rough.iter().map(|s| s.out.road_height[rear]).collect();
        assert!(
            f.iter().any(|&z| z.abs() > 1e-3),
            "no roughness under the front wheel"
        );
        let lag = peak_lag(&f, &r, 400);
        println!(
            "wheel {front} -> {rear}: peak cross-correlation at {lag} samples, wheelbase / speed = \
             {expected:.2} samples"
        );
        assert!(
            (lag as f64 - expected).abs() <= 1.0,
            "lag {lag} samples, expected {expected:.2}"
        );
    }
}

/// The largest change of wheel `k`'s load from its first value, N, and the largest |roll|, deg.
fn excursion(samples: &[Sample], k: usize) -> (f64, f64) {
    let f0 = samples[0].out.wheel_load[k];
    samples.iter().fold((0.0, 0.0), |(df, roll), s| {
        (
            df.max((s.out.wheel_load[k] - f0).abs()),
            roll.max(s.out.roll.abs().to_degrees()),
        )
    })
}

#[test]
fn the_bar_carries_a_one_sided_bump_into_the_opposite_wheel() {
    let v = paper().with_road(shipped("bump-left.toml"));
    let mut opposite = Vec::new();
    for bar in [BarMode::None, BarMode::Passive] {
        let samples = run(&v, "straight", bar, 40.0, 5.0);
        let (df_fr, roll) = excursion(&samples, 1);
        let (df_fl, _) = excursion(&samples, 0);
        println!(
            "{}: 5 cm bump under the left wheels at 40 km/h: FL load changes by up to {df_fl:.0} N, \
             FR (the opposite wheel) by {df_fr:.0} N; roll up to {roll:.3} deg",
            bar.label()
        );
        assert!(
            df_fl > 1000.0,
            "the bump hardly loaded its own wheel ({df_fl:.0} N)"
        );
        opposite.push(df_fr);
    }
    assert!(
        opposite[1] > 1.5 * opposite[0],
        "with the bar the opposite wheel's load changes by {:.0} N, without it by {:.0} N",
        opposite[1],
        opposite[0]
    );
}

#[test]
fn a_wheel_leaves_the_road_where_it_drops_away_faster_than_the_wheel_follows() {
    // A 10 cm step down under the left wheels, taken at 60 km/h: the road falls away in
    // 2 cm, about 1.2 ms, far faster than the wheel (wheel hop near 10 Hz) can follow.
    let v = paper().with_road(road(
        "sample_m = 0.005\n[[section]]\nsurface = \"flat\"\nlength_m = 20.0\n\
         [[section]]\nsurface = \"step\"\nlength_m = 30.0\nheight_m = -0.1\nside = \"left\"\n",
    ));
    let samples = run(&v, "straight", BarMode::Passive, 60.0, 3.0);
    let lifted: Vec<&Sample> = samples.iter().filter(|s| s.out.wheel_lifted()[0]).collect();
    assert!(
        !lifted.is_empty(),
        "the front-left wheel never left the road"
    );
    let first = lifted[0];
    println!(
        "FL off the road from {:.3} s ({} ms in all); road under it {:.3} m",
        first.time,
        lifted.len(),
        first.out.road_height[0]
    );
    // It lifts at the step (20 m ahead of the CG's start is the front axle's 20 m minus l1).
    assert!(first.out.road_height[0] < -0.02);
    // And lands again: the car ends on the lower level with every wheel on the road.
    let end = samples.last().unwrap().out;
    assert!(
        end.wheel_lifted().iter().all(|l| !l),
        "{:?}",
        end.wheel_load
    );
    assert!((end.road_height[0] + 0.1).abs() < 1e-9 && end.road_height[1] == 0.0);
}

#[test]
fn the_road_friction_limits_the_tires_but_keeps_their_cornering_stiffness() {
    let ice = |mu: f64| {
        paper().with_road(road(&format!(
            "[[section]]\nsurface = \"flat\"\nlength_m = 1000.0\nmu = {mu}\n"
        )))
    };
    let max_ay = |v: &Vehicle, rule: &str| {
        run(v, rule, BarMode::Passive, 80.0, 5.0)
            .iter()
            .map(|s| s.out.lateral_accel.abs())
            .fold(0.0, f64::max)
    };
    // ISO 7401 step steer to 4 m/s^2 on the dry road: in the tires' linear range.
    let dry = max_ay(&paper(), "step-steer");
    let wet = max_ay(&ice(0.8), "step-steer");
    let icy = max_ay(&ice(0.2), "step-steer");
    println!(
        "step steer at 80 km/h: max |ay| dry {dry:.2}, mu 0.8 {wet:.2}, mu 0.2 {icy:.2} m/s^2"
    );
    // The similarity method keeps the slope at zero slip: a small demand is met on a wet road
    // almost as on a dry one; on ice the tires saturate near mu g.
    assert!(
        (wet - dry).abs() < 0.1 * dry,
        "dry {dry:.2}, mu 0.8 {wet:.2}"
    );
    assert!(icy < 0.2 * 9.81 * 1.1, "mu 0.2 gave {icy:.2} m/s^2");
    assert!(icy > 0.5 * 0.2 * 9.81, "mu 0.2 gave only {icy:.2} m/s^2");
}

#[test]
fn doubling_the_road_s_amplitude_doubles_the_body_s_weighted_acceleration() {
    // Class D is class C's PSD times 4: with the same seed its heights are C's times 2. Close
    // to linear at these amplitudes, the body's Wk-weighted RMS acceleration doubles too.
    let ride = |file: &str| {
        let v = paper().with_road(shipped(file));
        let samples = run(&v, "straight", BarMode::Passive, 80.0, 10.0);
        rollplant::sim::Ride::of(&samples, v.static_loads()).unwrap()
    };
    let (c, d) = (ride("iso-c.toml"), ride("iso-d.toml"));
    let ratio = d.rms_accel_wk_mps2 / c.rms_accel_wk_mps2;
    println!(
        "80 km/h, passive bar: Wk RMS class C {:.3}, class D {:.3} m/s^2: ratio {ratio:.3}",
        c.rms_accel_wk_mps2, d.rms_accel_wk_mps2
    );
    assert!((ratio - 2.0).abs() <= 0.1, "ratio {ratio}");
    assert!(c.rms_accel_wk_mps2 > 0.3, "{c:?}");
}

#[test]
fn road_check_plots_the_profile_and_each_iso_section_s_psd_against_its_class() {
    let svg = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("road-check-iso-c.svg");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .args(["road", "check", "hil-config/roads/iso-c.toml", "--plot"])
        .arg(&svg)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("(class C)"), "{text}");
    let drawn = std::fs::read_to_string(&svg).unwrap();
    for label in [
        "road profile",
        "left track",
        "class C line",
        "class C lower bound",
        "right track, measured",
    ] {
        assert!(drawn.contains(label), "the plot lacks {label}");
    }
    assert!(
        drawn.matches("<polyline").count() >= 7,
        "two profiles, three class lines, two PSDs"
    );
}
