//! The modes at straight driving beside their textbook estimates, and the RK4 step they allow.

use super::closed_form;
use crate::model::{BarMode, BarTravel, Inputs, Mode, ModeKind, State, Vehicle};
use serde::Serialize;

/// One mode of the model with the textbook estimate beside it.
#[derive(Debug, Clone, Serialize)]
pub struct ModeRow {
    /// The mode (eigenvalue, frequency, damping ratio, participation).
    #[serde(flatten)]
    pub mode: Mode,
    /// The label of its kind.
    pub label: &'static str,
    /// The textbook estimate of its natural frequency, Hz, where there is one.
    pub estimate_hz: Option<f64>,
    /// The textbook estimate of its damping ratio, where there is one.
    pub estimate_damping: Option<f64>,
    /// Which formula the estimate is.
    pub estimate: &'static str,
}

/// RK4's stability for these modes at one step.
#[derive(Debug, Clone, Serialize)]
pub struct Rk4Stability {
    /// The step, s.
    pub dt_s: f64,
    /// The largest |lambda| dt over the modes (RK4 holds up to 2.785 on the real axis and
    /// 2.828 on the imaginary).
    pub max_lambda_dt: f64,
    /// The largest stable step, s: the smallest over the modes of [`Mode::rk4_stable_step`].
    pub stable_step_s: f64,
    /// The mode that sets it.
    pub limiting_mode: &'static str,
    /// Its natural frequency, Hz.
    pub limiting_frequency_hz: f64,
    /// Whether `dt_s` is within the stable step.
    pub stable: bool,
}

impl Rk4Stability {
    /// The stability of `modes` at step `dt` (s); `None` when there are no modes.
    pub fn of(modes: &[Mode], dt: f64) -> Option<Self> {
        let limiting = modes
            .iter()
            .min_by(|a, b| a.rk4_stable_step().total_cmp(&b.rk4_stable_step()))?;
        let stable_step = limiting.rk4_stable_step();
        Some(Self {
            dt_s: dt,
            max_lambda_dt: modes.iter().map(|m| m.magnitude() * dt).fold(0.0, f64::max),
            stable_step_s: stable_step,
            limiting_mode: limiting.kind.label(),
            limiting_frequency_hz: limiting.natural_frequency_hz,
            stable: dt <= stable_step,
        })
    }
}

/// The modes at straight driving at `speed` (m/s) with `bar`, slowest first, each with its
/// estimate; `None` if the eigen-solver fails.
pub fn modes(vehicle: &Vehicle, speed: f64, bar: BarMode) -> Option<Vec<ModeRow>> {
    let p = vehicle.params();
    let lin = vehicle.linearize(&State::straight(speed), &Inputs::new(bar, speed));
    let bounce = closed_form::bounce_pitch(p);
    let track = closed_form::single_track(p, speed);
    let first_order = |tau: f64| 1.0 / (tau * std::f64::consts::TAU);
    // The per-wheel reading's bar pushes one wheel of each axle away from its rest: no
    // textbook wheel modes for it.
    let wheel_estimates = bar == BarMode::None || p.stabilizer_bar.travel != BarTravel::PerWheel;
    let rows = lin
        .modes()?
        .into_iter()
        .map(|mode| {
            let (hz, zeta, formula) = match mode.kind {
                ModeKind::BodyHeave => (
                    Some(bounce.heave_hz),
                    None,
                    "heave-pitch 2-DOF on ride rates K KT / (K + KT)",
                ),
                ModeKind::BodyPitch => (
                    Some(bounce.pitch_hz),
                    None,
                    "heave-pitch 2-DOF on ride rates K KT / (K + KT)",
                ),
                ModeKind::BodyRoll => (
                    closed_form::roll_hz(p, bar),
                    None,
                    "sqrt((K_phi - m_s g h) / (I_x + m_s h^2)) / 2 pi",
                ),
                ModeKind::FrontWheelHop
                | ModeKind::RearWheelHop
                | ModeKind::FrontAxleTramp
                | ModeKind::RearAxleTramp
                    if !wheel_estimates =>
                {
                    (None, None, "none for the per-wheel reading")
                }
                ModeKind::FrontWheelHop | ModeKind::RearWheelHop => {
                    let axle = usize::from(mode.kind == ModeKind::RearWheelHop);
                    (
                        Some(closed_form::wheel_hop_hz(p, axle)),
                        Some(closed_form::wheel_hop_damping(p, axle)),
                        "sqrt((K + KT) / m_u) / 2 pi, C / (2 sqrt((K + KT) m_u))",
                    )
                }
                ModeKind::FrontAxleTramp | ModeKind::RearAxleTramp => {
                    let axle = usize::from(mode.kind == ModeKind::RearAxleTramp);
                    (
                        Some(closed_form::axle_tramp_hz(p, axle, bar)),
                        None,
                        "sqrt((K + KT + 2 k_bar) / m_u) / 2 pi",
                    )
                }
                ModeKind::YawSideslip => (
                    Some(track.yaw_mode_hz),
                    Some(track.yaw_mode_damping),
                    "single-track model, cornering stiffness at static load",
                ),
                ModeKind::Speed => (
                    Some(first_order(p.speed_hold.time_constant_s)),
                    Some(1.0),
                    "1 / (2 pi tau) of the speed hold",
                ),
                ModeKind::BarActuator => (
                    Some(first_order(p.active_bar.time_constant_s)),
                    Some(1.0),
                    "1 / (2 pi tau) of the actuator",
                ),
            };
            ModeRow {
                label: mode.kind.label(),
                mode,
                estimate_hz: hz,
                estimate_damping: zeta,
                estimate: formula,
            }
        })
        .collect();
    Some(rows)
}
