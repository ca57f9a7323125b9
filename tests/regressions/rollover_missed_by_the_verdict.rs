//! A tall car in a fishhook at 100 km/h, in lockstep: the plant raised Rollover and froze, yet
//! `rolled_over` read 0 and `max = 0` passed. The step that rolls over leaves the plant Faulted,
//! and the lockstep runner kept only the samples of Running ticks, so no sample ever reached the
//! rollover angle. The verdict now takes the plant's own report, and the rollover step's sample.

use std::path::PathBuf;
use std::process::Command;

/// The shipped vehicle with its CG 0.9 m above the roll axis (0.58 m shipped).
fn tall_car(dir: &std::path::Path) -> PathBuf {
    let shipped =
        std::fs::read_to_string(super::common::repo().join("hil-config/vehicle.toml")).unwrap();
    let tall = shipped.replace("cg_to_roll_axis_m = 0.58 ", "cg_to_roll_axis_m = 0.90 ");
    assert_ne!(tall, shipped, "the shipped file has the CG height");
    let path = dir.join("tall-car.toml");
    std::fs::write(&path, tall).unwrap();
    path
}

const SUITE: &str = r#"name = "tall-car"
[[case]]
name = "fishhook-100-passive"
maneuver = "fishhook"
speed_kmh = 100
bar = "passive"
duration_s = 4.0
[[case.expect]]
metric = "rolled_over"
max = 0
[[case.expect]]
metric = "rolled_over_at_s"
min = 0
[[case.expect]]
metric = "max_roll_deg"
max = 90
"#;

#[test]
fn a_rollover_the_plant_raised_fails_the_case_with_its_time() {
    let dir =
        std::env::temp_dir().join(format!("rollplant-regress-rollover-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let vehicle = tall_car(&dir);
    let suite = dir.join("suite.toml");
    std::fs::write(&suite, SUITE).unwrap();
    let bin = env!("CARGO_BIN_EXE_rollplant");

    // The offline simulator's rollover time for the same car and manoeuvre.
    let sim = Command::new(bin)
        .args([
            "simulate",
            "--maneuver",
            "fishhook",
            "--speed-kmh",
            "100",
            "--vehicle",
        ])
        .arg(&vehicle)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&sim.stdout);
    let at: f64 = text
        .lines()
        .find_map(|l| {
            l.strip_prefix("ROLLED OVER")?
                .trim()
                .strip_prefix("at ")?
                .split(' ')
                .next()?
                .parse()
                .ok()
        })
        .unwrap_or_else(|| panic!("simulate reported no rollover:\n{text}"));

    let out = Command::new(bin)
        .args(["test", "--lockstep", "--json", "--vehicle"])
        .arg(&vehicle)
        .arg(&suite)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "the case fails");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let case = &v["cases"][0];
    let measured = |m: &str| {
        case["checks"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["metric"] == m)
            .and_then(|c| c["measured"].as_f64())
            .unwrap_or_else(|| panic!("{m} not measured: {case}"))
    };
    assert_eq!(measured("rolled_over"), 1.0, "{case}");
    let t = measured("rolled_over_at_s");
    // The campaign's ECU steers over the bus, a tick behind the simulator's exact rule.
    assert!(
        (t - at).abs() <= 0.01,
        "rolled over at {t} s, simulate says {at} s"
    );
    assert!(measured("max_roll_deg") > 30.0, "{case}");
    assert!(
        case["faults_seen"]
            .as_array()
            .unwrap()
            .iter()
            .any(|f| f == "Rollover"),
        "{case}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
