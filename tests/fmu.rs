//! The FMU (crates/rollplant-fmu) as an outside tool sees it: built by `scripts/build-fmu.sh`,
//! loaded, validated and simulated by FMPy (tests/python/fmu_check.py, from `.venv`). A missing
//! FMPy or a failed build fails these tests (no skip).

mod common;

use rollplant::bus::quantity::Output;
use rollplant::maneuver::{self, SteeringRule};
use rollplant::model::quantities::{Physical, PhysicalValues};
use rollplant::model::{BarMode, Vehicle, VehicleParams};
use rollplant::sim::{SimSettings, simulate};
use serde_json::{Value, json};
use std::path::PathBuf;
use std::process::Command;

/// Builds the FMU with the script into a file of this test's own (tests run in parallel).
fn build(name: &str) -> PathBuf {
    let out = common::repo().join(format!("target/fmu-test/{name}.fmu"));
    let status = Command::new("bash")
        .arg(common::repo().join("scripts/build-fmu.sh"))
        .arg(&out)
        .current_dir(common::repo())
        .status()
        .expect("run scripts/build-fmu.sh");
    assert!(status.success(), "scripts/build-fmu.sh failed: {status}");
    out
}

/// Runs the FMPy checker; fails with instructions when FMPy is missing.
fn fmpy(mode: &str, req: Value) -> Value {
    let py = common::python();
    let ok = Command::new(&py)
        .args(["-c", "import fmpy"])
        .status()
        .is_ok_and(|s| s.success());
    assert!(
        ok,
        "no fmpy in {}: run scripts/python-env.sh (it pins fmpy)",
        py.display()
    );
    common::run_json("fmu_check.py", &[mode], &req)
}

const DT: f64 = 1e-3;

/// The paper-fig5 rule's angle at every 1 ms step of `duration` s, as the offline simulator
/// samples it (and the rule itself).
fn fig5_inputs(rule: &SteeringRule, duration: f64) -> (Vec<f64>, Vec<f64>) {
    let n = (duration / DT).round() as usize;
    let times: Vec<f64> = (0..=n).map(|k| k as f64 * DT).collect();
    let angles = times.iter().map(|&t| rule.angle_at(t)).collect();
    (times, angles)
}

fn bar_code(bar: BarMode) -> i64 {
    match bar {
        BarMode::None => 0,
        BarMode::Passive => 1,
        BarMode::Active => 2,
    }
}

/// The FMU's run (FMPy's simulate_fmu) of `rule` at `kmh` with `bar`, sampled every `step` s.
fn fmu_run(fmu: &PathBuf, rule: &SteeringRule, kmh: f64, bar: BarMode, step: f64) -> Value {
    let (times, angles) = fig5_inputs(rule, rule.duration_s);
    fmpy(
        "simulate",
        json!({"fmu": fmu, "stop": rule.duration_s, "step": step, "bar_mode": bar_code(bar),
               "speed": kmh / 3.6, "times": times, "angles": angles}),
    )
}

/// `rollplant simulate`'s run (the same function) of `rule`.
fn sim_run(v: &Vehicle, rule: &SteeringRule, kmh: f64, bar: BarMode) -> Vec<PhysicalValues> {
    let s = SimSettings {
        speed: kmh / 3.6,
        bar_mode: bar,
        hold_speed: true,
        dt: DT,
        duration: rule.duration_s,
    };
    let (samples, _) = simulate(v, rule, &s).unwrap();
    samples
        .iter()
        .map(|s| PhysicalValues::of(v, &s.out))
        .collect()
}

fn series(r: &Value, name: &str) -> Vec<f64> {
    r["outputs"][name]
        .as_array()
        .unwrap_or_else(|| panic!("no output {name}"))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn float_outputs() -> impl Iterator<Item = Physical> {
    Physical::ALL
        .iter()
        .copied()
        .filter(|q| !rollplant_fmu::is_flag(*q))
}

#[test]
fn fmpy_validates_the_fmu_without_a_problem() {
    let fmu = build("validate");
    let r = fmpy("validate", json!({"fmu": fmu}));
    assert_eq!(r["problems"], json!([]), "{r}");
}

#[test]
fn the_fmu_reproduces_simulate_bit_for_bit_at_1_ms() {
    let fmu = build("bits");
    let rule = maneuver::named("paper-fig5").unwrap();
    let v = Vehicle::new(VehicleParams::paper());
    let want = sim_run(&v, &rule, 75.0, BarMode::Passive);
    let got = fmu_run(&fmu, &rule, 75.0, BarMode::Passive, DT);
    let time = r_time(&got);
    assert_eq!(time.len(), want.len(), "samples");
    let mut compared = 0;
    for q in float_outputs() {
        let s = series(&got, q.name());
        for (k, (a, b)) in s.iter().zip(&want).enumerate() {
            assert_eq!(
                a.to_bits(),
                b.get(q).to_bits(),
                "{} at t = {} s: FMU {a} vs simulate {}",
                q.name(),
                time[k],
                b.get(q)
            );
            compared += 1;
        }
    }
    println!(
        "{compared} values ({} samples x {} outputs) equal bit for bit",
        want.len(),
        compared / want.len()
    );
}

fn r_time(r: &Value) -> Vec<f64> {
    r["time"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn at_10_ms_the_fmu_matches_simulate_with_the_input_held_over_the_step() {
    // FMI co-simulation holds the inputs over a communication step; the same held input as a
    // steering rule (each 10 ms value kept to 9.5 ms, then the next) run by `simulate` at 1 ms.
    let fmu = build("ten_ms");
    let rule = maneuver::named("paper-fig5").unwrap();
    let mut csv = String::from("time_s,road_wheel_angle_deg\n");
    let n = (rule.duration_s / 0.01).round() as usize;
    for k in 0..=n {
        let t = k as f64 * 0.01;
        let a = rule.angle_at(t).to_degrees();
        csv += &format!("{t:?},{a:?}\n{:?},{a:?}\n", t + 0.0095);
    }
    let mut held = SteeringRule::parse("held", &csv).unwrap();
    held.duration_s = rule.duration_s;
    let v = Vehicle::new(VehicleParams::paper());
    let want = sim_run(&v, &held, 75.0, BarMode::Passive);
    let got = fmu_run(&fmu, &held, 75.0, BarMode::Passive, 0.01);
    let time = r_time(&got);
    assert_eq!(time.len(), n + 1);
    let mut worst = 0.0f64;
    for q in float_outputs() {
        let s = series(&got, q.name());
        let scale = want.iter().map(|w| w.get(q).abs()).fold(0.0, f64::max);
        for (k, a) in s.iter().enumerate() {
            let b = want[k * 10].get(q);
            let rel = (a - b).abs() / scale.max(1e-300);
            worst = worst.max(rel);
            assert!(
                rel <= 1e-9,
                "{} at t = {} s: FMU {a} vs simulate {b}",
                q.name(),
                time[k]
            );
        }
    }
    println!("10 ms communication step: largest difference {worst:e} of each output's range");
}

#[test]
fn the_four_reproduce_cases_give_the_reproduce_table() {
    let fmu = build("reproduce");
    let rule = maneuver::named("paper-fig5").unwrap();
    let v = Vehicle::new(VehicleParams::paper());
    let table = rollplant::report::reproduce(&v, &rule, DT, rule.duration_s).unwrap();
    for case in &table {
        let r = fmu_run(&fmu, &rule, case.speed_kmh, case.bar, DT);
        let roll = series(&r, "roll");
        let max_roll_deg = roll
            .iter()
            .map(|x| x.abs())
            .fold(0.0, f64::max)
            .to_degrees();
        let min_load = [
            "wheel_load_fl",
            "wheel_load_fr",
            "wheel_load_rl",
            "wheel_load_rr",
        ]
        .iter()
        .flat_map(|w| series(&r, w))
        .fold(f64::INFINITY, f64::min);
        println!(
            "{} km/h {:?}: max roll {max_roll_deg} deg (table {}), min load {min_load} N (table {})",
            case.speed_kmh, case.bar, case.max_roll_deg, case.min_wheel_load_n
        );
        assert_eq!(max_roll_deg, case.max_roll_deg);
        assert_eq!(min_load, case.min_wheel_load_n);
    }
}

#[test]
fn a_state_saved_at_1_s_and_restored_gives_the_rest_bit_for_bit() {
    let fmu = build("state");
    let rule = maneuver::named("paper-fig5").unwrap();
    let (times, angles) = fig5_inputs(&rule, rule.duration_s);
    let r = fmpy(
        "state",
        json!({"fmu": fmu, "stop": rule.duration_s, "step": DT, "bar_mode": 1,
               "speed": 75.0 / 3.6, "times": times, "angles": angles, "save_at": 1.0}),
    );
    let (first, again) = (
        r["first"].as_array().unwrap(),
        r["again"].as_array().unwrap(),
    );
    assert_eq!(first.len(), 7000);
    assert_eq!(first, again, "the run after the restored state differs");
    // And it is simulate's run from 1 s on.
    let v = Vehicle::new(VehicleParams::paper());
    let want = sim_run(&v, &rule, 75.0, BarMode::Passive);
    for (k, row) in again.iter().enumerate() {
        for (q, x) in float_outputs().zip(row.as_array().unwrap()) {
            assert_eq!(
                x.as_f64().unwrap(),
                want[1001 + k].get(q),
                "{} step {k}",
                q.name()
            );
        }
    }
}

#[test]
fn a_hundred_instances_created_and_freed_leave_the_rss_flat() {
    let fmu = build("instances");
    let r = fmpy("instances", json!({"fmu": fmu, "n": 100}));
    let rss: Vec<i64> = r["rss_kb"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_i64().unwrap())
        .collect();
    let (after_10, after_100) = (rss[9], rss[99]);
    println!("RSS after 10 instances {after_10} kB, after 100 {after_100} kB");
    // An instance holds the vehicle and its tables; 90 leaked would be megabytes.
    assert!(
        after_100 - after_10 <= 256,
        "RSS grew {} kB from instance 10 to 100",
        after_100 - after_10
    );
}

#[test]
fn a_communication_step_that_is_not_a_multiple_is_refused_with_a_logged_error() {
    let fmu = build("bad_step");
    let r = fmpy("bad_step", json!({"fmu": fmu, "step": 0.0015}));
    assert!(
        r["raised"].as_str().is_some_and(|e| e.contains("error")),
        "{r}"
    );
    let messages = r["messages"].as_array().unwrap();
    assert!(
        messages.iter().any(|m| m[0] == 3
            && m[1] == "logStatusError"
            && m[2].as_str().unwrap().contains("not a whole multiple")),
        "{r}"
    );
    assert_eq!(r["time_after"], json!(0.002));
}

/// The FMU's outputs are the model's physical catalogue; every bus output is either one of them
/// (in its edge unit) or named here as not physical, so that the two lists cannot drift.
#[test]
fn the_fmu_outputs_are_the_bus_catalogues_physical_quantities() {
    let xml = rollplant_fmu::model_description();
    let outputs: Vec<&str> = xml
        .lines()
        .filter(|l| l.contains(r#"causality="output""#))
        .map(|l| l.split('"').nth(1).unwrap())
        .collect();
    let physical: Vec<&str> = Physical::ALL.iter().map(|q| q.name()).collect();
    assert_eq!(outputs, physical);
    let not_physical = |q: Output| {
        matches!(
            q,
            Output::SteeringWheelAngle
                | Output::TickCounter
                | Output::SteerCounterEcho
                | Output::Mode
                | Output::OverrunCount
                | Output::WorstLatenessUs
                | Output::FaultBits
                | Output::CaughtUpSteps
                | Output::RxDrops
        ) || Output::FAULTS.contains(&q)
    };
    let mut covered: Vec<Physical> = vec![Physical::WheelLiftOff, Physical::RolledOver];
    for &q in Output::ALL {
        match q.physical() {
            Some((p, _)) => {
                assert!(!not_physical(q), "{q:?}");
                covered.push(p);
            }
            None => assert!(not_physical(q), "{q:?} is neither mapped nor named here"),
        }
    }
    covered.sort();
    assert_eq!(
        covered,
        Physical::ALL,
        "every physical quantity is on the bus"
    );
    // The two flags are the bus's lift-off and rollover fault bits, taken at one instant.
    assert!(Output::FAULTS.contains(&Output::FaultWheelLiftOff));
    assert!(Output::FAULTS.contains(&Output::FaultRollover));
}
