//! The command line as a user meets it: `analyze --json` on the shipped files, `reproduce
//! --vehicle` beside the paper reading, and a vehicle file that RK4 cannot step.

mod common;

use common::rollplant;

#[test]
fn analyze_json_gives_modes_and_cornering_figures_for_both_shipped_files() {
    let out = rollplant(&["analyze", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let vehicles = v["vehicles"].as_array().unwrap();
    assert_eq!(vehicles.len(), 2);
    let travels: Vec<&str> = vehicles
        .iter()
        .map(|a| a["bar_travel"].as_str().unwrap())
        .collect();
    assert_eq!(travels, ["left_right_difference", "suspension_relative"]);
    for a in vehicles {
        let modes = a["modes"].as_array().unwrap();
        assert!(modes.len() >= 10, "{modes:?}");
        assert!(
            modes
                .iter()
                .all(|m| m["natural_frequency_hz"].as_f64().unwrap() > 0.0)
        );
        assert!(a["rk4"]["stable"].as_bool().unwrap());
        let c = &a["cornering"][0];
        for key in [
            "roll_gradient_deg_per_g",
            "understeer_gradient_deg_per_g",
            "yaw_rate_gain_per_s",
            "characteristic_speed_kmh",
            "max_lateral_accel_g",
        ] {
            assert!(c[key].as_f64().unwrap().is_finite(), "{key}");
        }
        assert!(
            c["load_transfer_linear"]["moment_balance"]
                .as_f64()
                .is_some()
        );
    }
    // The paper reading's shortfall is reported, the physical bar's balance holds.
    let balance = |k: usize| {
        vehicles[k]["cornering"][0]["load_transfer_linear"]["moment_balance"]
            .as_f64()
            .unwrap()
    };
    assert!(balance(0) < 0.85 && (balance(1) - 1.0).abs() < 0.01);
}

#[test]
fn analyze_text_and_plots() {
    let dir = std::env::temp_dir().join(format!("rollplant-analyze-{}", std::process::id()));
    let out = rollplant(&[
        "analyze",
        "--speed-kmh",
        "60",
        "--bar",
        "active",
        "--vehicle",
        "hil-config/vehicle-physical.toml",
        "--plot",
        dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("front wheel hop") && text.contains("roll gradient"),
        "{text}"
    );
    for f in [
        "roll-vs-ay.svg",
        "handling-diagram.svg",
        "wheel-loads-vs-ay.svg",
        "ride-bode.svg",
        "ride-bode.png",
    ] {
        assert!(std::fs::metadata(dir.join(f)).unwrap().len() > 1000, "{f}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn reproduce_with_another_vehicle_shows_the_paper_reading_beside_it() {
    let dir = std::env::temp_dir().join(format!("rollplant-reproduce-{}", std::process::id()));
    let out = rollplant(&[
        "reproduce",
        "--vehicle",
        "hil-config/vehicle-physical.toml",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("Paper reading (hil-config/vehicle.toml)"),
        "{text}"
    );
    assert_eq!(text.matches("| 75 km/h | passive |").count(), 2, "{text}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_vehicle_rk4_cannot_step_is_refused_by_name_mode_and_step() {
    // Tried as a hostile user would: each value passes its range check, together the front
    // wheels hop at 500 Hz, which RK4 at 1 ms cannot follow.
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("hil-config/vehicle.toml"),
    )
    .unwrap()
    .replacen("unsprung_mass_kg = 50.0", "unsprung_mass_kg = 1.0", 1)
    .replacen("tire_vertical_npm = 158300.0", "tire_vertical_npm = 1e7", 1);
    let file = std::env::temp_dir().join(format!("rollplant-hostile-{}.toml", std::process::id()));
    std::fs::write(&file, text).unwrap();
    let path = file.to_str().unwrap();
    for args in [
        vec![
            "simulate",
            "--maneuver",
            "paper-fig5",
            "--speed-kmh",
            "75",
            "--vehicle",
            path,
        ],
        vec!["analyze", "--vehicle", path],
    ] {
        let out = rollplant(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(
            err.contains(path)
                && err.contains("front")
                && err.contains("Hz")
                && err.contains("at most dt"),
            "{err}"
        );
    }
    // At a step it allows, the same file runs.
    let out = rollplant(&[
        "simulate",
        "--maneuver",
        "paper-fig5",
        "--speed-kmh",
        "75",
        "--vehicle",
        path,
        "--dt",
        "0.0002",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::remove_file(&file).unwrap();
}
