//! The steady-state cornering figures of a sweep: roll and understeer gradients, yaw-rate gain,
//! characteristic speed, the first wheel lift-off and the lateral load-transfer balance, each
//! beside its closed form.

use super::closed_form::{self, CorneringEstimate};
use super::steady_state::{SteadyPoint, Sweep, SweepEnd, sweep};
use crate::model::{BarMode, Vehicle, WHEEL_NAMES};
use serde::Serialize;

/// The linear range: steady states up to this lateral acceleration, in g.
pub const LINEAR_RANGE_G: f64 = 0.3;

/// Where the load-transfer balance is also shown beside the linear range: the sweep's last
/// point (the lift-off, or the tires' limit).
#[derive(Debug, Clone, Serialize)]
pub struct LoadTransfer {
    /// Lateral acceleration of the point, g.
    pub lateral_accel_g: f64,
    /// Roll angle, deg.
    pub roll_deg: f64,
    /// Load transferred per axle, (F_right - F_left) / 2, N.
    pub axle_transfer_n: [f64; 2],
    /// Load-transfer couple per axle t_i (F_right - F_left), N m.
    pub axle_couple_nm: [f64; 2],
    /// The body's roll moment m_s h (a_y cos phi + g sin phi), N m.
    pub body_roll_moment_nm: f64,
    /// Each axle's couple over the body's roll moment.
    pub axle_share: [f64; 2],
    /// Total couple over the body's roll moment: 1 when the moment balance holds.
    pub moment_balance: f64,
    /// The rigid-axle formula's shares (closed form), where there is one.
    pub estimate_share: Option<[f64; 2]>,
}

/// One steady state of the sweep in edge units.
#[derive(Debug, Clone, Serialize)]
pub struct SteadyRow {
    /// Road-wheel angle, deg.
    pub road_wheel_angle_deg: f64,
    /// Lateral acceleration, g.
    pub lateral_accel_g: f64,
    /// Roll angle, deg.
    pub roll_deg: f64,
    /// Sideslip angle, deg.
    pub sideslip_deg: f64,
    /// Yaw rate, deg/s.
    pub yaw_rate_dps: f64,
    /// Vertical load per wheel (FL, FR, RL, RR), N.
    pub wheel_load_n: [f64; 4],
}

impl SteadyRow {
    fn new(q: &SteadyPoint, g: f64) -> Self {
        Self {
            road_wheel_angle_deg: q.road_wheel_angle.to_degrees(),
            lateral_accel_g: q.lateral_accel / g,
            roll_deg: q.roll.to_degrees(),
            sideslip_deg: q.sideslip.to_degrees(),
            yaw_rate_dps: q.yaw_rate.to_degrees(),
            wheel_load_n: q.wheel_load,
        }
    }
}

/// The first wheel to lift off in the sweep.
#[derive(Debug, Clone, Serialize)]
pub struct LiftOff {
    /// Which wheel.
    pub wheel: &'static str,
    /// Lateral acceleration at lift-off, g.
    pub lateral_accel_g: f64,
    /// Road-wheel angle at lift-off, deg.
    pub road_wheel_angle_deg: f64,
    /// Roll angle at lift-off, deg.
    pub roll_deg: f64,
}

/// The steady-state figures of one bar setting, in edge units.
#[derive(Debug, Clone, Serialize)]
pub struct Cornering {
    /// The bar setting.
    pub bar: BarMode,
    /// Roll gradient in the linear range, deg/g.
    pub roll_gradient_deg_per_g: f64,
    /// Its closed form m_s h / (K_phi - m_s g h), deg/g.
    pub roll_gradient_estimate_deg_per_g: Option<f64>,
    /// Understeer gradient d(delta - L r / v) / d a_y in the linear range, deg/g.
    pub understeer_gradient_deg_per_g: f64,
    /// The same at the origin (the sweep's first step, 0.05 deg of steer): without the load
    /// transfer's effect, which grows with a_y^2.
    pub understeer_gradient_origin_deg_per_g: f64,
    /// The same between the linear range and 0.6 g (or the sweep's end), deg/g: what the load
    /// transfer's effect on the tires adds at larger lateral acceleration.
    pub understeer_gradient_high_deg_per_g: Option<f64>,
    /// Steady-state yaw-rate gain r / delta in the linear range, 1/s.
    pub yaw_rate_gain_per_s: f64,
    /// Sideslip gradient in the linear range, deg/g.
    pub sideslip_gradient_deg_per_g: f64,
    /// Characteristic speed sqrt(g L / K) (understeer) or critical speed (oversteer), km/h,
    /// from the linear-range understeer gradient.
    pub characteristic_speed_kmh: f64,
    /// Whether that speed is critical (oversteer).
    pub critical: bool,
    /// The first wheel lift-off, if the sweep reached one before the tires' limit.
    pub lift_off: Option<LiftOff>,
    /// The largest steady lateral acceleration of the sweep, g.
    pub max_lateral_accel_g: f64,
    /// The lightest wheel at the sweep's last point, and its load, N.
    pub lightest_wheel: (&'static str, f64),
    /// Why the sweep ended.
    pub sweep_end: SweepEnd,
    /// The load-transfer balance at the linear range's end (0.3 g).
    pub load_transfer_linear: LoadTransfer,
    /// The load-transfer balance at the sweep's last point.
    pub load_transfer_last: LoadTransfer,
    /// Every point of the sweep, in edge units.
    pub points: Vec<SteadyRow>,
    /// The sweep itself, in SI units (plotted, not serialised).
    #[serde(skip)]
    pub sweep: Sweep,
}

impl Cornering {
    /// Sweeps `vehicle` at `speed` (m/s) with `bar` and reduces the sweep; `None` if there is
    /// no steady state at straight driving.
    pub fn of(vehicle: &Vehicle, speed: f64, bar: BarMode) -> Option<Self> {
        let p = vehicle.params();
        let g = p.body.gravity_mps2;
        let l = p.wheelbase();
        let s = sweep(vehicle, speed, bar)?;
        let linear = LINEAR_RANGE_G * g;
        let per_g = |rad_per_accel: f64| (rad_per_accel * g).to_degrees();
        let ay = |q: &SteadyPoint| q.lateral_accel;
        let understeer = |q: &SteadyPoint| q.road_wheel_angle - l * q.yaw_rate / q.speed;
        let roll_gradient = per_g(s.slope(linear, ay, |q| q.roll));
        let k = s.slope(linear, ay, understeer); // rad per m/s^2
        // Secant of the understeer angle from the linear range's end to 0.6 g or the end.
        let (a, b) = (s.nearest(linear), s.nearest(2.0 * linear));
        let high = (b.lateral_accel - a.lateral_accel > 0.05 * g)
            .then(|| per_g((understeer(b) - understeer(a)) / (b.lateral_accel - a.lateral_accel)));
        let estimate = closed_form::cornering(p, bar);
        let last = *s.last();
        let lightest = (0..4)
            .min_by(|&i, &j| last.wheel_load[i].total_cmp(&last.wheel_load[j]))
            .unwrap_or(0);
        let lift_off = (s.end == SweepEnd::WheelLift).then(|| LiftOff {
            wheel: WHEEL_NAMES[lightest],
            lateral_accel_g: last.lateral_accel / g,
            road_wheel_angle_deg: last.road_wheel_angle.to_degrees(),
            roll_deg: last.roll.to_degrees(),
        });
        Some(Self {
            bar,
            roll_gradient_deg_per_g: roll_gradient,
            roll_gradient_estimate_deg_per_g: estimate.as_ref().map(|e| e.roll_gradient_deg_per_g),
            understeer_gradient_deg_per_g: per_g(k),
            understeer_gradient_origin_deg_per_g: s
                .points
                .get(1)
                .map_or(f64::NAN, |q| per_g(understeer(q) / q.lateral_accel)),
            understeer_gradient_high_deg_per_g: high,
            yaw_rate_gain_per_s: s.slope(linear, |q| q.road_wheel_angle, |q| q.yaw_rate),
            sideslip_gradient_deg_per_g: per_g(s.slope(linear, ay, |q| q.sideslip)),
            characteristic_speed_kmh: (l / k.abs()).sqrt() * 3.6,
            critical: k < 0.0,
            lift_off,
            max_lateral_accel_g: last.lateral_accel / g,
            lightest_wheel: (WHEEL_NAMES[lightest], last.wheel_load[lightest]),
            sweep_end: s.end,
            load_transfer_linear: load_transfer(vehicle, s.nearest(linear), estimate.as_ref()),
            load_transfer_last: load_transfer(vehicle, &last, estimate.as_ref()),
            points: s.points.iter().map(|q| SteadyRow::new(q, g)).collect(),
            sweep: s,
        })
    }
}

/// The load-transfer balance at one steady state.
fn load_transfer(
    vehicle: &Vehicle,
    q: &SteadyPoint,
    estimate: Option<&CorneringEstimate>,
) -> LoadTransfer {
    let p = vehicle.params();
    let b = &p.body;
    let half_track = [p.front.half_track_m, p.rear.half_track_m];
    let couple = q.load_transfer_couple(half_track);
    let body = b.sprung_mass_kg
        * b.cg_to_roll_axis_m
        * (q.lateral_accel * q.roll.cos() + b.gravity_mps2 * q.roll.sin());
    LoadTransfer {
        lateral_accel_g: q.lateral_accel / b.gravity_mps2,
        roll_deg: q.roll.to_degrees(),
        axle_transfer_n: [0, 1].map(|i| couple[i] / (2.0 * half_track[i])),
        axle_couple_nm: couple,
        body_roll_moment_nm: body,
        axle_share: couple.map(|c| c / body),
        moment_balance: (couple[0] + couple[1]) / body,
        estimate_share: estimate.map(|e| e.load_transfer_share),
    }
}
