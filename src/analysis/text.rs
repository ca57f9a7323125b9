//! The analysis as text for the terminal.

use super::VehicleAnalysis;
use super::cornering::{Cornering, LoadTransfer};
use crate::model::BarMode;
use std::fmt::Write;

fn bar_name(bar: BarMode) -> &'static str {
    match bar {
        BarMode::None => "no bar",
        BarMode::Passive => "passive bar",
        BarMode::Active => "active bar (no command)",
    }
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "-".to_string(), |v| format!("{v:.digits$}"))
}

/// The whole report of one vehicle.
pub(super) fn report(a: &VehicleAnalysis) -> String {
    let mut t = String::new();
    let travel = serde_json::to_value(a.bar_travel)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default();
    let _ = writeln!(
        t,
        "== {} (bar travel: {travel}), {:.0} km/h, {}",
        a.vehicle,
        a.speed_kmh,
        bar_name(a.bar)
    );
    let _ = writeln!(
        t,
        "\nModes at straight driving (model | textbook estimate):"
    );
    let _ = writeln!(
        t,
        "| mode | f (Hz) | zeta | f est. (Hz) | zeta est. | dominant states |"
    );
    let _ = writeln!(t, "|---|---|---|---|---|---|");
    for r in &a.modes {
        let states: Vec<String> = r
            .mode
            .participation
            .iter()
            .take(3)
            .map(|(g, p)| format!("{g} {:.0} %", 100.0 * p))
            .collect();
        let times = if r.mode.multiplicity > 1 {
            format!(" (x{})", r.mode.multiplicity)
        } else {
            String::new()
        };
        let _ = writeln!(
            t,
            "| {}{times} | {:.3} | {:.3} | {} | {} | {} |",
            r.label,
            r.mode.natural_frequency_hz,
            r.mode.damping_ratio,
            opt(r.estimate_hz, 3),
            opt(r.estimate_damping, 3),
            states.join(", ")
        );
    }
    let k = &a.rk4;
    let _ = writeln!(
        t,
        "\nRK4 at dt = {:.4} s: largest |lambda| dt = {:.3} (limit 2.785 real, 2.828 imaginary); \
largest stable step {:.4} s, set by {} ({:.1} Hz){}",
        k.dt_s,
        k.max_lambda_dt,
        k.stable_step_s,
        k.limiting_mode,
        k.limiting_frequency_hz,
        if k.stable {
            ""
        } else {
            "  UNSTABLE AT THIS STEP"
        }
    );
    let st = &a.single_track;
    let _ = writeln!(
        t,
        "\nSingle-track estimate (cornering stiffness at static load {:.0} / {:.0} N/deg per axle): \
understeer gradient {:.3} deg/g ({:.3} with aligning moments), yaw-rate gain {:.3} 1/s, \
{} speed {:.0} km/h",
        st.axle_cornering_stiffness_n_per_rad[0].to_radians(),
        st.axle_cornering_stiffness_n_per_rad[1].to_radians(),
        st.understeer_gradient_deg_per_g,
        st.understeer_gradient_with_aligning_deg_per_g,
        st.yaw_rate_gain_per_s,
        if st.critical {
            "critical"
        } else {
            "characteristic"
        },
        st.characteristic_speed_kmh
    );
    for c in &a.cornering {
        cornering(&mut t, c, a.static_stability_factor_g);
    }
    ride(&mut t, a);
    t
}

fn ride(t: &mut String, a: &VehicleAnalysis) {
    let _ = writeln!(
        t,
        "\nRide at {:.0} km/h (linear model, the road r_ij as its input; ISO 8608 class means, \
         coherent tracks):",
        a.speed_kmh
    );
    let classes: Vec<String> = super::RIDE_CLASSES.iter().map(char::to_string).collect();
    let _ = writeln!(
        t,
        "| bar | body bounce peak (Hz) | wheel hop peak front / rear (Hz) | Wk RMS {} (m/s^2) | \
         We RMS roll {} (rad/s^2) |",
        classes.join(" / "),
        classes.join(" / ")
    );
    let _ = writeln!(t, "|---|---|---|---|---|");
    for r in &a.ride {
        let wk: Vec<String> = r
            .expected
            .iter()
            .map(|e| format!("{:.3}", e.rms_accel_wk_mps2))
            .collect();
        let we: Vec<String> = r
            .expected
            .iter()
            .map(|e| format!("{:.4}", e.rms_roll_accel_we))
            .collect();
        let _ = writeln!(
            t,
            "| {} | {:.3} | {:.2} / {:.2} | {} | {} |",
            bar_name(r.bar),
            r.heave_peak_hz,
            r.wheel_hop_peak_hz[0],
            r.wheel_hop_peak_hz[1],
            wk.join(" / "),
            we.join(" / ")
        );
    }
}

fn cornering(t: &mut String, c: &Cornering, ssf: f64) {
    let _ = writeln!(
        t,
        "\nSteady-state cornering, {} ({} points, Newton from the previous one; linear range up to {} g):",
        bar_name(c.bar),
        c.sweep.points.len(),
        super::LINEAR_RANGE_G
    );
    let _ = writeln!(
        t,
        "  roll gradient        {:7.3} deg/g   closed form m_s h / (K_phi - m_s g h): {} deg/g",
        c.roll_gradient_deg_per_g,
        opt(c.roll_gradient_estimate_deg_per_g, 3)
    );
    let _ = writeln!(
        t,
        "  understeer gradient  {:7.3} deg/g   (at the origin {:.3}, 0.3-0.6 g {} deg/g)",
        c.understeer_gradient_deg_per_g,
        c.understeer_gradient_origin_deg_per_g,
        opt(c.understeer_gradient_high_deg_per_g, 3)
    );
    let _ = writeln!(
        t,
        "  sideslip gradient    {:7.3} deg/g; yaw-rate gain {:.3} 1/s; {} speed {:.0} km/h",
        c.sideslip_gradient_deg_per_g,
        c.yaw_rate_gain_per_s,
        if c.critical {
            "critical"
        } else {
            "characteristic"
        },
        c.characteristic_speed_kmh
    );
    match &c.lift_off {
        Some(l) => {
            let _ = writeln!(
                t,
                "  first wheel lift-off {} at {:.3} g (road wheel {:.2} deg, roll {:.2} deg); \
static stability factor T / (2 h) = {ssf:.3} g",
                l.wheel, l.lateral_accel_g, l.road_wheel_angle_deg, l.roll_deg
            );
        }
        None => {
            let _ = writeln!(
                t,
                "  no wheel lift-off up to {:.3} g ({:?}; lightest wheel {} at {:.0} N); \
static stability factor T / (2 h) = {ssf:.3} g",
                c.max_lateral_accel_g, c.sweep_end, c.lightest_wheel.0, c.lightest_wheel.1
            );
        }
    }
    balance(t, "linear range", &c.load_transfer_linear);
    balance(t, "last point", &c.load_transfer_last);
    let _ = writeln!(
        t,
        "  | a_y (g) | steer (deg) | roll (deg) | sideslip (deg) | yaw rate (deg/s) | FL / FR / RL / RR (N) |"
    );
    let _ = writeln!(t, "  |---|---|---|---|---|---|");
    // The first point past each tenth of a g, and the last.
    let mut next = 0.0;
    for (k, r) in c.points.iter().enumerate() {
        if r.lateral_accel_g + 1e-9 >= next || k + 1 == c.points.len() {
            let l = r.wheel_load_n;
            let _ = writeln!(
                t,
                "  | {:.3} | {:.2} | {:.2} | {:.2} | {:.2} | {:.0} / {:.0} / {:.0} / {:.0} |",
                r.lateral_accel_g,
                r.road_wheel_angle_deg,
                r.roll_deg,
                r.sideslip_deg,
                r.yaw_rate_dps,
                l[0],
                l[1],
                l[2],
                l[3]
            );
            next = (r.lateral_accel_g * 10.0).floor() / 10.0 + 0.1;
        }
    }
}

fn balance(t: &mut String, name: &str, l: &LoadTransfer) {
    let estimate = l.estimate_share.map_or_else(
        || "no closed form".to_string(),
        |s| {
            format!(
                "rigid-axle formula {:.3} / {:.3}, total {:.3}",
                s[0],
                s[1],
                s[0] + s[1]
            )
        },
    );
    let _ = writeln!(
        t,
        "  load transfer at {:.3} g ({name}): front {:.0} N, rear {:.0} N per wheel; couple {:.0} + {:.0} = {:.0} N m \
against the body's roll moment {:.0} N m: shares {:.3} / {:.3}, balance {:.3}{} ({estimate})",
        l.lateral_accel_g,
        l.axle_transfer_n[0],
        l.axle_transfer_n[1],
        l.axle_couple_nm[0],
        l.axle_couple_nm[1],
        l.axle_couple_nm[0] + l.axle_couple_nm[1],
        l.body_roll_moment_nm,
        l.axle_share[0],
        l.axle_share[1],
        l.moment_balance,
        if (l.moment_balance - 1.0).abs() > 0.01 {
            format!(
                ": {:.1} % SHORT OF THE MOMENT BALANCE",
                100.0 * (1.0 - l.moment_balance)
            )
        } else {
            String::new()
        }
    );
}
