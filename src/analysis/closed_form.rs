//! Textbook estimates from the parameter file alone (never from the model's right-hand side):
//! what the modes, the roll gradient, the load transfer and the understeer gradient should be,
//! to hold the model against.
//!
//! Notation per axle i: t half-track, K spring and C damper per wheel, KT tire vertical
//! stiffness, m_u unsprung mass, k_b the bar's linear rate at the wheel, motion_ratio^2 over
//! eq. (3)'s small-force compliance. Body: m_s sprung mass, h = h_phi (the model has no roll
//! centre height, so the roll axis is at the ground and all lateral load transfer passes through
//! the suspension).

use crate::model::{BarMode, BarTravel, VehicleParams};
use serde::Serialize;
use std::f64::consts::TAU;

/// The bar's linear wheel rate k_b, N/m: motion_ratio^2 / eq. (3)'s compliance at small force,
/// ((b+d)^3 + c^3) / (3 EJx) + c^2 (a+b) / GJp.
pub fn bar_wheel_rate(p: &VehicleParams) -> f64 {
    let s = &p.stabilizer_bar;
    let compliance = ((s.b_m + s.d_m).powi(3) + s.c_m.powi(3)) / (3.0 * s.bending_stiffness_nm2)
        + s.c_m * s.c_m * (s.a_m + s.b_m) / s.torsional_stiffness_nm2;
    s.motion_ratio * s.motion_ratio / compliance
}

/// Ride rate per wheel, N/m: spring and tire in series, K KT / (K + KT).
pub fn ride_rate(p: &VehicleParams, axle: usize) -> f64 {
    let a = p.axle(axle);
    a.spring_npm * a.tire_vertical_npm / (a.spring_npm + a.tire_vertical_npm)
}

/// Wheel hop (both wheels of an axle in phase, body still), Hz: sqrt((K + KT) / m_u) / 2 pi.
pub fn wheel_hop_hz(p: &VehicleParams, axle: usize) -> f64 {
    let a = p.axle(axle);
    ((a.spring_npm + a.tire_vertical_npm) / a.unsprung_mass_kg).sqrt() / TAU
}

/// Axle tramp (the wheels in opposite phase, body still), Hz: the bar adds 2 k_b per wheel in
/// the left-right difference and suspension-relative readings, sqrt((K + KT + 2 k_b) / m_u) /
/// 2 pi (the per-wheel reading is given without it; it has no such estimate).
pub fn axle_tramp_hz(p: &VehicleParams, axle: usize, bar: BarMode) -> f64 {
    let a = p.axle(axle);
    let bar_rate = if bar == BarMode::None || p.stabilizer_bar.travel == BarTravel::PerWheel {
        0.0
    } else {
        2.0 * bar_wheel_rate(p)
    };
    ((a.spring_npm + a.tire_vertical_npm + bar_rate) / a.unsprung_mass_kg).sqrt() / TAU
}

/// Damping ratio of wheel hop with the body still: C / (2 sqrt((K + KT) m_u)).
pub fn wheel_hop_damping(p: &VehicleParams, axle: usize) -> f64 {
    let a = p.axle(axle);
    a.damper_nspm / (2.0 * ((a.spring_npm + a.tire_vertical_npm) * a.unsprung_mass_kg).sqrt())
}

/// Body bounce and pitch from the ride rates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BouncePitch {
    /// The heave-dominated mode of the two-degree-of-freedom heave-pitch system, Hz.
    pub heave_hz: f64,
    /// The pitch-dominated one, Hz.
    pub pitch_hz: f64,
    /// Uncoupled heave, sqrt(2 (k_f + k_r) / m_s) / 2 pi, Hz: the one-line estimate.
    pub uncoupled_heave_hz: f64,
}

/// Body bounce and pitch on the ride rates, with masses m_s and I_y + m_s h_theta^2 (the
/// model's pitch inertia, eq. 1): the roots of the heave-pitch system's characteristic
/// quadratic, each named by where its mode shape puts more kinetic energy.
pub fn bounce_pitch(p: &VehicleParams) -> BouncePitch {
    let b = &p.body;
    let (kf, kr) = (2.0 * ride_rate(p, 0), 2.0 * ride_rate(p, 1));
    let (l1, l2) = (b.cg_to_front_axle_m, b.cg_to_rear_axle_m);
    let m = b.sprung_mass_kg;
    let inertia = b.pitch_inertia_kgm2 + m * b.cg_to_pitch_axis_m.powi(2);
    let (k11, k12, k22) = (kf + kr, kf * l1 - kr * l2, kf * l1 * l1 + kr * l2 * l2);
    // det(K - w^2 M) = 0: m I w^4 - (k11 I + k22 m) w^2 + (k11 k22 - k12^2) = 0.
    let (qa, qb, qc) = (m * inertia, k11 * inertia + k22 * m, k11 * k22 - k12 * k12);
    let root = (qb * qb - 4.0 * qa * qc).sqrt();
    let w2 = [(qb - root) / (2.0 * qa), (qb + root) / (2.0 * qa)];
    // Mode shape: (k11 - w^2 m) z + k12 theta = 0; heave-dominated when m z^2 > I theta^2.
    let heave_dominated = |w2: f64| {
        let (z, theta) = (k12, -(k11 - w2 * m));
        m * z * z >= inertia * theta * theta
    };
    let hz = |w2: f64| w2.sqrt() / TAU;
    let (heave, pitch) = if heave_dominated(w2[0]) || !heave_dominated(w2[1]) {
        (w2[0], w2[1])
    } else {
        (w2[1], w2[0])
    };
    BouncePitch {
        heave_hz: hz(heave),
        pitch_hz: hz(pitch),
        uncoupled_heave_hz: (k11 / m).sqrt() / TAU,
    }
}

/// Body roll, Hz: sqrt((K_phi - m_s g h) / (I_x + m_s h^2)) / 2 pi, on the roll stiffness of
/// [`axle_roll_stiffness`] (the wheels taken as massless here). `None` for the per-wheel
/// reading.
pub fn roll_hz(p: &VehicleParams, bar: BarMode) -> Option<f64> {
    let b = &p.body;
    let k = axle_roll_stiffness(p, 0, bar)? + axle_roll_stiffness(p, 1, bar)?;
    let h = b.cg_to_roll_axis_m;
    let stiffness = k - b.sprung_mass_kg * b.gravity_mps2 * h;
    Some((stiffness / (b.roll_inertia_kgm2 + b.sprung_mass_kg * h * h)).sqrt() / TAU)
}

/// Roll stiffness of one axle, N m/rad, the body's roll against the ground, as the bar
/// reading builds it:
/// - no bar: springs 2 K t^2 in series with tires 2 KT t^2;
/// - `suspension_relative` (a physical bar between body and axle): springs and bar in parallel,
///   2 K t^2 + 4 k_b t^2, in series with the tires;
/// - `left_right_difference` (eq. 1 as written: the bar between the two wheels only): the bar
///   sits beside the tires, springs 2 K t^2 in series with 2 (KT + 2 k_b) t^2.
///
/// `None` for the `per_wheel` reading, which has no restoring closed form.
pub fn axle_roll_stiffness(p: &VehicleParams, axle: usize, bar: BarMode) -> Option<f64> {
    let a = p.axle(axle);
    let t2 = a.half_track_m * a.half_track_m;
    let series = |x: f64, y: f64| x * y / (x + y);
    let (spring, tire) = (2.0 * a.spring_npm * t2, 2.0 * a.tire_vertical_npm * t2);
    let kb = 2.0 * bar_wheel_rate(p) * t2;
    Some(match (bar, p.stabilizer_bar.travel) {
        (BarMode::None, _) => series(spring, tire),
        (_, BarTravel::SuspensionRelative) => series(spring + 2.0 * kb, tire),
        (_, BarTravel::LeftRightDifference) => series(spring, tire + 2.0 * kb),
        (_, BarTravel::PerWheel) => return None,
    })
}

/// The closed-form steady-state cornering figures of one vehicle and bar setting.
#[derive(Debug, Clone, Serialize)]
pub struct CorneringEstimate {
    /// Roll stiffness per axle (front, rear), N m/rad.
    pub axle_roll_stiffness_nm_per_rad: [f64; 2],
    /// Roll gradient m_s h / (K_phi - m_s g h), deg/g.
    pub roll_gradient_deg_per_g: f64,
    /// The share of the body's roll moment each axle's tires carry as load transfer, the
    /// rigid-axle formula with no roll-centre height: K_phi,i / K_phi for a bar that reacts on
    /// the body; for eq. (1)'s reading the tires carry only KT / (KT + 2 k_b) of what the axle
    /// transmits, the rest is the bar's unreacted couple.
    pub load_transfer_share: [f64; 2],
    /// Total load-transfer couple over the body's roll moment m_s h (a_y cos phi + g sin phi):
    /// 1 when the moment balance holds.
    pub moment_balance: f64,
}

/// The rigid-axle roll and load-transfer estimate for `bar`; `None` for the per-wheel reading.
pub fn cornering(p: &VehicleParams, bar: BarMode) -> Option<CorneringEstimate> {
    let k = [
        axle_roll_stiffness(p, 0, bar)?,
        axle_roll_stiffness(p, 1, bar)?,
    ];
    let total = k[0] + k[1];
    let b = &p.body;
    let mgh = b.sprung_mass_kg * b.gravity_mps2 * b.cg_to_roll_axis_m;
    let gradient = b.sprung_mass_kg * b.cg_to_roll_axis_m / (total - mgh); // rad per m/s^2
    let unreacted =
        bar != BarMode::None && p.stabilizer_bar.travel == BarTravel::LeftRightDifference;
    let share: [f64; 2] = std::array::from_fn(|i| {
        let carried = if unreacted {
            let kt = p.axle(i).tire_vertical_npm;
            kt / (kt + 2.0 * bar_wheel_rate(p))
        } else {
            1.0
        };
        k[i] / total * carried
    });
    Some(CorneringEstimate {
        axle_roll_stiffness_nm_per_rad: k,
        roll_gradient_deg_per_g: (gradient * b.gravity_mps2).to_degrees(),
        load_transfer_share: share,
        moment_balance: share[0] + share[1],
    })
}

/// One tire's cornering stiffness at vertical load `fz` (N), N/rad: BCD of the Magic Formula
/// (\[B87\]: a3 sin(a4 atan(a5 Fz)), N/deg with Fz in kN).
pub fn cornering_stiffness(p: &VehicleParams, fz: f64) -> f64 {
    let a = &p.tire.lateral_a;
    (a[2] * (a[3] * (a[4] * fz * 1e-3).atan()).sin()).to_degrees()
}

/// One tire's aligning stiffness at load `fz`, N m/rad, positive restoring: minus the slope of
/// M_z at zero slip (\[B87\]: (c3 Fz^2 + c4 Fz) exp(-c5 Fz), N m/deg).
pub fn aligning_stiffness(p: &VehicleParams, fz: f64) -> f64 {
    let c = &p.tire.aligning_c_coeffs;
    let fz_kn = fz * 1e-3;
    -((c[2] * fz_kn + c[3]) * fz_kn * (-c[4] * fz_kn).exp()).to_degrees()
}

/// The single-track (bicycle) estimates with each axle's two tires at their static load.
#[derive(Debug, Clone, Serialize)]
pub struct SingleTrack {
    /// Axle cornering stiffness (front, rear), N/rad.
    pub axle_cornering_stiffness_n_per_rad: [f64; 2],
    /// Understeer gradient W_f / C_f - W_r / C_r, deg/g (W the axle's static load).
    pub understeer_gradient_deg_per_g: f64,
    /// The same with the tires' aligning moments in the yaw balance, deg/g.
    pub understeer_gradient_with_aligning_deg_per_g: f64,
    /// Characteristic speed sqrt(g L / K) (understeer) or critical speed sqrt(-g L / K)
    /// (oversteer), km/h, from the gradient without aligning moments.
    pub characteristic_speed_kmh: f64,
    /// Whether that speed is critical (oversteer) rather than characteristic.
    pub critical: bool,
    /// Steady-state yaw-rate gain v / (L + K v^2 / g) at the given speed, 1/s.
    pub yaw_rate_gain_per_s: f64,
    /// The yaw/sideslip mode at the given speed, Hz, and its damping ratio (lateral velocity
    /// and yaw rate with the total mass and I_z; no aligning moments).
    pub yaw_mode_hz: f64,
    /// Damping ratio of that mode (above 1: two real roots, the frequency is their geometric
    /// mean).
    pub yaw_mode_damping: f64,
}

/// The single-track estimates at `speed`, m/s.
pub fn single_track(p: &VehicleParams, speed: f64) -> SingleTrack {
    let g = p.body.gravity_mps2;
    let (l1, l2, l) = (
        p.body.cg_to_front_axle_m,
        p.body.cg_to_rear_axle_m,
        p.wheelbase(),
    );
    let load = [p.static_wheel_load(0), p.static_wheel_load(1)];
    let c = load.map(|fz| 2.0 * cornering_stiffness(p, fz));
    let cm = load.map(|fz| 2.0 * aligning_stiffness(p, fz));
    let w = load.map(|fz| 2.0 * fz);
    let k = w[0] / c[0] - w[1] / c[1]; // rad per g
    // With aligning moments: yaw balance l1 C_f a_f - C_Mf a_f - l2 C_r a_r - C_Mr a_r = 0 and
    // lateral C_f a_f + C_r a_r = m a_y; delta - L/R = a_f - a_r.
    let m = p.total_mass();
    let ratio = (l1 * c[0] - cm[0]) / (l2 * c[1] + cm[1]);
    let alpha_f = m * g / (c[0] + c[1] * ratio); // per g
    let k_aligning = alpha_f * (1.0 - ratio);
    let iz = p.body.yaw_inertia_kgm2;
    let (a11, a12) = (
        -(c[0] + c[1]) / (m * speed),
        -(l1 * c[0] - l2 * c[1]) / (m * speed) - speed,
    );
    let (a21, a22) = (
        -(l1 * c[0] - l2 * c[1]) / (iz * speed),
        -(l1 * l1 * c[0] + l2 * l2 * c[1]) / (iz * speed),
    );
    let wn = (a11 * a22 - a12 * a21).sqrt();
    SingleTrack {
        axle_cornering_stiffness_n_per_rad: c,
        understeer_gradient_deg_per_g: k.to_degrees(),
        understeer_gradient_with_aligning_deg_per_g: k_aligning.to_degrees(),
        characteristic_speed_kmh: (g * l / k.abs()).sqrt() * 3.6,
        critical: k < 0.0,
        yaw_rate_gain_per_s: speed / (l + k * speed * speed / g),
        yaw_mode_hz: wn / TAU,
        yaw_mode_damping: -(a11 + a22) / (2.0 * wn),
    }
}

/// Static stability factor T / (2 h), g: full track T = 2 t (the mean of the axles) over twice
/// the CG height, here h_phi (the roll axis is at the ground). The rigid-vehicle rollover
/// threshold; a compliant body lifts a wheel earlier.
pub fn static_stability_factor(p: &VehicleParams) -> f64 {
    let track = p.front.half_track_m + p.rear.half_track_m; // mean full track
    track / (2.0 * p.body.cg_to_roll_axis_m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_calculations_for_the_paper_car() {
        let p = VehicleParams::paper();
        // sqrt((30000 + 158300) / 50) / 2 pi = 9.767 Hz.
        assert!((wheel_hop_hz(&p, 0) - 9.767).abs() < 1e-3);
        // model.md: eq. (3) linearised is 63.1 kN/m at the bar end; 0.532^2 of it at the wheel.
        assert!((bar_wheel_rate(&p) / (0.532 * 0.532) - 63_140.0).abs() < 100.0);
        // model.md: about 1027 N/deg at 4 kN.
        assert!((cornering_stiffness(&p, 4000.0).to_radians() - 1027.0).abs() < 2.0);
        assert!((static_stability_factor(&p) - 1.2543).abs() < 1e-3);
        let bp = bounce_pitch(&p);
        assert!(bp.heave_hz < bp.pitch_hz && bp.uncoupled_heave_hz > 0.0);
        // Eq. (1)'s bar leaves KT / (KT + 2 k_b) = 81.6 % of the body's moment on the tires.
        let c = cornering(&p, BarMode::Passive).unwrap();
        assert!(
            (c.moment_balance - 0.816).abs() < 0.002,
            "{}",
            c.moment_balance
        );
        assert!((cornering(&p, BarMode::None).unwrap().moment_balance - 1.0).abs() < 1e-12);
    }
}
