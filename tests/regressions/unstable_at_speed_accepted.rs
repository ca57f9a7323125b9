//! A vehicle file inside every range whose handling modes RK4 cannot step at speed was accepted:
//! the stability check looked at the modes at rest only. With a yaw inertia of 50 kg m^2 (range
//! 10-1e6) `simulate` at 10 km/h reported 0.455 m/s^2 of lateral acceleration where a 20x
//! smaller step gives 0.347. The check now covers the modes driving straight over the plant's
//! speed range and names the mode and the speed.

use std::process::Command;

fn simulate(vehicle: &std::path::Path, extra: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .args([
            "simulate",
            "--maneuver",
            "step-steer",
            "--speed-kmh",
            "10",
            "--vehicle",
        ])
        .arg(vehicle)
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn a_vehicle_unstable_at_speed_is_refused_naming_the_mode_and_speed() {
    let shipped =
        std::fs::read_to_string(super::common::repo().join("hil-config/vehicle.toml")).unwrap();
    let light = shipped.replace("yaw_inertia_kgm2 = 2520.0 ", "yaw_inertia_kgm2 = 50.0 ");
    assert_ne!(light, shipped);
    let path =
        std::env::temp_dir().join(format!("rollplant-regress-yaw-{}.toml", std::process::id()));
    std::fs::write(&path, light).unwrap();

    let out = simulate(&path, &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "accepted");
    for needed in [
        "yaw / sideslip",
        "driving straight at",
        "km/h",
        "allows at most dt =",
    ] {
        assert!(err.contains(needed), "`{needed}` missing: {err}");
    }
    // At a step it allows, the same file runs.
    let out = simulate(&path, &["--dt", "0.00005"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let _ = std::fs::remove_file(&path);
}
