//! `torque_lag` took any time constant in (0, 10] s, in suites and over FAULT_CTRL. Below what
//! RK4 at the plant's step can carry (the step over 2.785) the lag's integration blew up: at
//! 1e-4 s the bar torque reached 1e9 N m against a 3,000 N m limit, one FAULT_CTRL frame with
//! 1e-30 wrote -2.4e94 N m into the CSV, and at 1e-9 s every check of a case passed. Such a time
//! constant is now refused with the limit named; one the step carries stays bounded.

use std::process::Command;

use rollplant::bus::BusProfile;
use rollplant::plant::fault_ctrl::FaultCtrl;
use rollplant::plant::inject::FaultKind;

/// A suite of one active-bar case on paper-fig5 at 75 km/h with a `torque_lag` of `tau_s`.
fn suite(tau_s: f64) -> String {
    format!(
        r#"name = "lag"
[[case]]
name = "fig5-75-lag"
maneuver = "paper-fig5"
speed_kmh = 75
bar = "active"
duration_s = 3.0
[[case.fault]]
kind = "torque_lag"
value = {tau_s:e}
from_s = 1.0
to_s = 2.0
[[case.expect]]
metric = "max_bar_torque_nm"
max = 3000
[[case.expect]]
metric = "max_roll_deg"
max = 10
"#
    )
}

fn run_suite(name: &str, text: &str) -> std::process::Output {
    let path = std::env::temp_dir().join(format!(
        "rollplant-regress-{name}-{}.toml",
        std::process::id()
    ));
    std::fs::write(&path, text).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .current_dir(super::common::repo())
        .args(["test", "--lockstep"])
        .arg(&path)
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&path);
    out
}

#[test]
fn a_lag_below_the_step_is_refused_in_a_suite_naming_the_limit() {
    let out = run_suite("lag-short", &suite(1e-4));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "the suite cannot run: {err}");
    for needed in ["value", "0.0001 s", "3.590e-4 s", "0.001 s"] {
        assert!(err.contains(needed), "`{needed}` missing from: {err}");
    }
}

#[test]
fn a_lag_below_the_step_is_refused_over_fault_ctrl() {
    let profile = BusProfile::embedded().unwrap();
    for tau in [1e-30f32, 1e-9, 3e-4] {
        let e = FaultCtrl::fault(FaultKind::TorqueLag, 0, tau, &profile, 0.001).unwrap_err();
        assert!(e.to_string().contains("time constant"), "{tau}: {e}");
    }
    assert!(FaultCtrl::fault(FaultKind::TorqueLag, 0, 4e-4, &profile, 0.001).is_ok());
}

#[test]
fn a_lag_the_step_carries_keeps_the_torque_within_the_actuator_limit() {
    let out = run_suite("lag-ok", &suite(4e-4));
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}
