//! Plain-text reports for the terminal.

use super::reproduce::ReproducedCase;
use std::fmt::Write;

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
