//! Calibration residuals on the fitted figures: the paper's four cases (60 and 75 km/h, with and
//! without the bar) against the eight figures that the springs, the bar's motion ratio and the
//! reconstructed Figure 5 ramp of `hil-config/vehicle.toml` were fitted to
//! (`examples/calibrate.rs`). These are residuals of a fit, not evidence that the model is
//! valid: the out-of-sample checks are in `tests/vehicle_physics.rs`.
//!
//! The tolerances the project promises: max roll within 0.3 deg, loads within 20 %, and the bar
//! lowers roll and raises the minimum wheel load at both speeds.

use rollplant::maneuver;
use rollplant::model::{BarMode, Vehicle, VehicleParams};
use rollplant::report::{ReproducedCase, reproduce};

fn cases() -> Vec<ReproducedCase> {
    let v = Vehicle::new(VehicleParams::paper());
    reproduce(&v, &maneuver::named("paper-fig5").unwrap(), 1e-3, 8.0).unwrap()
}

#[test]
fn max_roll_within_0_3_deg_and_loads_within_20_percent_of_the_paper() {
    for c in cases() {
        assert!(
            c.roll_error_deg.abs() <= 0.3,
            "{} km/h {:?}: roll {:.3} vs {}",
            c.speed_kmh,
            c.bar,
            c.max_roll_deg,
            c.paper_max_roll_deg
        );
        assert!(
            c.load_error_ratio.abs() <= 0.2,
            "{} km/h {:?}: load {:.0} vs {}",
            c.speed_kmh,
            c.bar,
            c.min_wheel_load_n,
            c.paper_min_wheel_load_n
        );
        // The paper's minimum is at a rear wheel; in a left turn the inner one, "21" (RL).
        assert_eq!(c.min_wheel, "RL");
    }
}

#[test]
fn the_bar_lowers_roll_and_raises_the_minimum_load_at_both_speeds() {
    let cases = cases();
    for speed in [60.0, 75.0] {
        let get = |bar| {
            cases
                .iter()
                .find(|c| c.speed_kmh == speed && c.bar == bar)
                .unwrap()
        };
        let (none, passive) = (get(BarMode::None), get(BarMode::Passive));
        assert!(passive.max_roll_deg < none.max_roll_deg, "{speed} km/h");
        assert!(
            passive.min_wheel_load_n > none.min_wheel_load_n,
            "{speed} km/h"
        );
    }
}

#[test]
fn trajectories_with_and_without_the_bar_stay_close() {
    // The paper: the paths differ by under about 1 % at 60 km/h. This model's differ more (end
    // points 4.7 % of the path length apart at 60 km/h, 0.1 % at 75 km/h; see the README).
    let cases = cases();
    let get = |speed, bar| {
        cases
            .iter()
            .find(|c| c.speed_kmh == speed && c.bar == bar)
            .unwrap()
    };
    let (a, b) = (get(60.0, BarMode::None), get(60.0, BarMode::Passive));
    let path_len: f64 = a
        .samples
        .windows(2)
        .map(|w| (w[1].out.x - w[0].out.x).hypot(w[1].out.y - w[0].out.y))
        .sum();
    let end_gap = (a.summary.final_position_m[0] - b.summary.final_position_m[0])
        .hypot(a.summary.final_position_m[1] - b.summary.final_position_m[1]);
    assert!(
        end_gap / path_len < 0.05,
        "end points {end_gap:.2} m apart over {path_len:.0} m"
    );
}
