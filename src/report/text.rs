//! Plain-text reports for the terminal.

use super::reproduce::ReproducedCase;
use crate::model::WHEEL_NAMES;
use crate::sim::Summary;
use std::fmt::Write;

/// The run summary as a bench engineer reads it.
pub fn summary_text(s: &Summary) -> String {
    let mut t = String::new();
    if let Some(at) = s.rolled_over_at_s {
        let _ = writeln!(
            t,
            "ROLLED OVER           at {at:.3} s (the run stops there)"
        );
    }
    let w = &s.min_wheel_load;
    let _ = writeln!(
        t,
        "max |roll|            {:8.3} deg   at {:.3} s",
        s.max_roll_deg, s.max_roll_time_s
    );
    let _ = writeln!(
        t,
        "min wheel load        {:8.1} N     {} at {:.3} s{}",
        w.load_n,
        w.wheel,
        w.time_s,
        if s.wheel_lift_off {
            "  (WHEEL LIFT-OFF)"
        } else {
            ""
        }
    );
    let per_wheel: Vec<String> = WHEEL_NAMES
        .iter()
        .zip(s.min_load_per_wheel_n)
        .map(|(n, l)| format!("{n} {l:.0}"))
        .collect();
    let _ = writeln!(t, "min load per wheel    {} N", per_wheel.join(", "));
    let _ = writeln!(
        t,
        "max |lateral accel|   {:8.3} m/s^2 ({:.3} g)",
        s.max_lateral_accel_mps2,
        s.max_lateral_accel_mps2 / 9.81
    );
    let _ = writeln!(
        t,
        "max |load transfer|   front {:.3}, rear {:.3} (1 = lift-off)",
        s.max_load_transfer_ratio[0], s.max_load_transfer_ratio[1]
    );
    let _ = writeln!(
        t,
        "final position        X {:.2} m, Y {:.2} m, speed {:.2} km/h",
        s.final_position_m[0], s.final_position_m[1], s.final_speed_kmh
    );
    t
}

/// The reproduce table: model beside paper for each case.
pub fn reproduce_table(cases: &[ReproducedCase]) -> String {
    let mut t = String::new();
    let _ = writeln!(
        t,
        "| speed | bar | max roll model | max roll paper | diff | min load model | min load paper | diff | wheel |"
    );
    let _ = writeln!(t, "|---|---|---|---|---|---|---|---|---|");
    for c in cases {
        let _ = writeln!(
            t,
            "| {:.0} km/h | {} | {:.2} deg | {:.1} deg | {:+.2} deg | {:.0} N | {:.0} N | {:+.1} % | {} |",
            c.speed_kmh,
            serde_json::to_value(c.bar)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_default(),
            c.max_roll_deg,
            c.paper_max_roll_deg,
            c.roll_error_deg,
            c.min_wheel_load_n,
            c.paper_min_wheel_load_n,
            100.0 * c.load_error_ratio,
            c.min_wheel,
        );
    }
    t
}
