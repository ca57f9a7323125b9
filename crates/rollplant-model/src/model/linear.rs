//! The model linearised about an operating point: A = df/dx and B = df/du of the right-hand
//! side by central differences, the modes of A (eigenvalues with nalgebra's real Schur form,
//! eigenvectors by inverse iteration) labelled by the states they move, and the largest step
//! RK4 takes stably for each. Not on the step's path: [`Vehicle::linearize`] calls
//! [`Vehicle::derivative`] 51 times and allocates the eigen-decomposition.

use super::io::Inputs;
use super::state::{STATE_DIM, State};
use super::vehicle::Vehicle;
use nalgebra::{Complex, DMatrix, DVector, SMatrix, SVector, Schur};

/// Number of inputs in B's columns: road-wheel angle (rad), active-bar torque command front
/// and rear (N m).
pub const INPUT_DIM: usize = 3;

/// Relative step of the central differences, the cube root of the machine epsilon (6.1e-6).
///
/// A central difference of f at step h errs by about h^2 |f'''| / 6 (truncation) plus
/// eps |f| / h (rounding); with each state measured in its own scale s (below), over which f
/// changes by O(1) of itself, the sum is smallest near h = (3 eps)^(1/3) s, where both are
/// about eps^(2/3) = 4e-11 relative. The right-hand side is smooth where it is linearised
/// (no wheel lifted, no clamp reached); its two tables are C1 cubics and quintics whose knots
/// the small step crosses at most once, which adds error of the same order.
const RELATIVE_STEP: f64 = 6.055_454_452_393_343e-6;

/// Per state (order of [`crate::model::STATE_NAMES`]), the scale over which it changes the
/// right-hand side noticeably; the step is [`RELATIVE_STEP`] times this or the state's own
/// magnitude, whichever is larger. Heave and wheel travel in m (the tire deflects 30 mm
/// statically), angles in rad, rates per s, speeds in m/s, position in m, torques in N m.
const STATE_SCALE: [f64; STATE_DIM] = [
    0.01, 0.1, 0.01, 0.1, 0.01, 0.1, // body heave, roll, pitch and rates
    1e-3, 1e-3, 1e-3, 1e-3, 0.1, 0.1, 0.1, 0.1, // wheel heaves and rates
    1.0, 0.1, 0.01, 0.01, 1.0, 1.0, // vx, vy, yaw rate, yaw, X, Y
    10.0, 10.0, // bar torques
    1.0,  // distance
];

/// The same for the inputs: road-wheel angle (rad) and the two torque commands (N m).
const INPUT_SCALE: [f64; INPUT_DIM] = [1e-3, 10.0, 10.0];

/// The states of the motion's modes: all but yaw angle, position and distance, which are pure
/// integrators (the right-hand side depends on them only through their own rates, on a flat
/// road; four zero eigenvalues).
const MOTION_STATES: [usize; 19] = [
    0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 20, 21,
];

/// The states of the modes at rest: ride (body and wheels) and the two actuators. The planar
/// states are left out: at a standstill the slip angles are undefined.
const RIDE_STATES: [usize; 16] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 20, 21];

/// The model linearised at one operating point: dx/dt ~ f(x0, u0) + A (x - x0) + B (u - u0).
#[derive(Debug, Clone)]
pub struct Linearization {
    /// The operating point's state.
    pub state: State,
    /// The operating point's inputs (bar mode and drive stay fixed; B covers the rest).
    pub inputs: Inputs,
    /// f at the operating point (zero at an equilibrium, apart from yaw and position).
    pub rate: SVector<f64, STATE_DIM>,
    /// df/dx, rows and columns in the order of [`crate::model::STATE_NAMES`].
    pub a: SMatrix<f64, STATE_DIM, STATE_DIM>,
    /// df/du, columns road-wheel angle (per rad) and the torque commands (per N m).
    pub b: SMatrix<f64, STATE_DIM, INPUT_DIM>,
}

/// The inputs `u` with the values of B's columns replaced by `v`.
fn with_inputs(u: &Inputs, v: &[f64; INPUT_DIM]) -> Inputs {
    Inputs {
        road_wheel_angle: v[0],
        bar_torque_cmd: [v[1], v[2]],
        ..*u
    }
}

impl Vehicle {
    /// A and B at state `x` and inputs `u`, by central differences of
    /// [`Vehicle::derivative`] (step sizes: see the module's source, `RELATIVE_STEP`).
    pub fn linearize(&self, x: &State, u: &Inputs) -> Linearization {
        let f = |xv: &SVector<f64, STATE_DIM>, uv: &[f64; INPUT_DIM]| {
            self.derivative(&State::from_vector(xv), &with_inputs(u, uv))
                .0
                .to_vector()
        };
        let x0 = x.to_vector();
        let u0 = [u.road_wheel_angle, u.bar_torque_cmd[0], u.bar_torque_cmd[1]];
        let mut a = SMatrix::<f64, STATE_DIM, STATE_DIM>::zeros();
        for j in 0..STATE_DIM {
            let h = RELATIVE_STEP * STATE_SCALE[j].max(x0[j].abs());
            let (mut up, mut down) = (x0, x0);
            up[j] += h;
            down[j] -= h;
            // Divide by the step actually represented, not the one asked for.
            a.set_column(j, &((f(&up, &u0) - f(&down, &u0)) / (up[j] - down[j])));
        }
        let mut b = SMatrix::<f64, STATE_DIM, INPUT_DIM>::zeros();
        for j in 0..INPUT_DIM {
            let h = RELATIVE_STEP * INPUT_SCALE[j].max(u0[j].abs());
            let (mut up, mut down) = (u0, u0);
            up[j] += h;
            down[j] -= h;
            b.set_column(j, &((f(&x0, &up) - f(&x0, &down)) / (up[j] - down[j])));
        }
        Linearization {
            state: *x,
            inputs: *u,
            rate: f(&x0, &u0),
            a,
            b,
        }
    }
}

/// What a mode mainly moves, from its participation factors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ModeKind {
    /// Body bounce (heave), with some pitch.
    BodyHeave,
    /// Body pitch, with some heave.
    BodyPitch,
    /// Body roll.
    BodyRoll,
    /// The front wheels moving in phase (wheel hop).
    FrontWheelHop,
    /// The front wheels moving in opposite phase (axle tramp).
    FrontAxleTramp,
    /// The rear wheels in phase.
    RearWheelHop,
    /// The rear wheels in opposite phase.
    RearAxleTramp,
    /// Lateral velocity and yaw rate (the single-track model's pair).
    YawSideslip,
    /// The speed (the ideal drive's first-order approach, or an integrator when coasting).
    Speed,
    /// An active-bar actuator's lag (front and rear share one eigenvalue when their time
    /// constants are equal, as they are: multiplicity 2).
    BarActuator,
}

impl ModeKind {
    /// The label a vehicle-dynamics engineer reads.
    pub fn label(self) -> &'static str {
        match self {
            Self::BodyHeave => "body heave (bounce)",
            Self::BodyPitch => "body pitch",
            Self::BodyRoll => "body roll",
            Self::FrontWheelHop => "front wheel hop (in phase)",
            Self::FrontAxleTramp => "front axle tramp (anti-phase)",
            Self::RearWheelHop => "rear wheel hop (in phase)",
            Self::RearAxleTramp => "rear axle tramp (anti-phase)",
            Self::YawSideslip => "yaw / sideslip",
            Self::Speed => "speed",
            Self::BarActuator => "bar actuator lag",
        }
    }
}

/// The groups of states that participation is summed over, by state index.
fn group(state: usize) -> &'static str {
    match state {
        0 | 1 => "heave",
        2 | 3 => "roll",
        4 | 5 => "pitch",
        6 | 7 | 10 | 11 => "front wheels",
        8 | 9 | 12 | 13 => "rear wheels",
        14 => "speed",
        15 | 16 => "yaw/sideslip",
        20 | 21 => "actuators",
        _ => "yaw/position",
    }
}

/// One eigenvalue of A (of a conjugate pair, the one with positive imaginary part).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Mode {
    /// What it mainly moves.
    pub kind: ModeKind,
    /// Real part of the eigenvalue, 1/s.
    pub real: f64,
    /// Imaginary part, rad/s (0 for a first-order mode).
    pub imag: f64,
    /// Undamped natural frequency |lambda| / (2 pi), Hz.
    pub natural_frequency_hz: f64,
    /// Damping ratio -Re(lambda) / |lambda| (1 for a decaying first-order mode).
    pub damping_ratio: f64,
    /// Participation of each group of states (summing to 1), largest first, above 1 %.
    pub participation: Vec<(&'static str, f64)>,
    /// How many times the eigenvalue occurs (a repeated one is listed once).
    pub multiplicity: usize,
}

impl Mode {
    /// |lambda|, rad/s.
    pub fn magnitude(&self) -> f64 {
        self.real.hypot(self.imag)
    }

    /// The largest step, s, at which classic RK4 still damps this mode
    /// ([`rk4_stable_step`]); infinite for a growing or zero mode.
    pub fn rk4_stable_step(&self) -> f64 {
        rk4_stable_step(self.real, self.imag)
    }
}

/// RK4's stability limit on the negative real axis: a mode `-1/tau` is damped while the step is
/// at most this many time constants `tau` ([`rk4_stable_step`]`(-1, 0)`).
pub const RK4_STABLE_REAL: f64 = 2.785_293_563;

/// The largest step h, s, for which RK4's amplification |R(h lambda)| stays at most 1 for every
/// step up to h, where R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24 and lambda = `real` + i `imag`.
/// On the negative real axis that is 2.785 / |lambda|, on the imaginary axis 2.828 / |lambda|.
/// A mode that grows (or a zero eigenvalue) sets no limit: infinity.
pub fn rk4_stable_step(real: f64, imag: f64) -> f64 {
    let magnitude = real.hypot(imag);
    if real > 0.0 || magnitude == 0.0 || !magnitude.is_finite() {
        return f64::INFINITY;
    }
    let dir = Complex::new(real, imag) / magnitude;
    let grows = |t: f64| {
        let z = dir * t;
        let r = Complex::new(1.0, 0.0) + z * (1.0 + z * (0.5 + z * (1.0 / 6.0 + z / 24.0)));
        r.norm() > 1.0 + 1e-12
    };
    // March out to the first growth (the region's boundary lies within |z| < 3.2), then bisect.
    let mut t = 0.0;
    while t < 4.0 && !grows(t + 1e-3) {
        t += 1e-3;
    }
    let (mut lo, mut hi) = (t, t + 1e-3);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if grows(mid) { hi = mid } else { lo = mid }
    }
    lo / magnitude
}

impl Linearization {
    /// The modes of the motion (all states but yaw angle and position), slowest first; `None`
    /// if A is not finite or the eigen-solver does not converge.
    pub fn modes(&self) -> Option<Vec<Mode>> {
        self.modes_of(&MOTION_STATES)
    }

    /// The modes of the ride states and actuators alone: at rest, where the planar states have
    /// no defined slip.
    pub fn ride_modes(&self) -> Option<Vec<Mode>> {
        self.modes_of(&RIDE_STATES)
    }

    fn modes_of(&self, states: &[usize]) -> Option<Vec<Mode>> {
        let n = states.len();
        let a = DMatrix::from_fn(n, n, |i, j| self.a[(states[i], states[j])]);
        if !a.iter().all(|v| v.is_finite()) {
            return None;
        }
        let eigenvalues = Schur::try_new(a.clone(), f64::EPSILON, 100_000)?.complex_eigenvalues();
        let ac = a.map(|v| Complex::new(v, 0.0));
        let act = ac.transpose();
        let scale = a.amax().max(1.0);
        let mut modes: Vec<Mode> = eigenvalues
            .iter()
            .filter(|l| l.im >= 0.0)
            .map(|&lambda| {
                let right = eigenvector(&ac, lambda, scale);
                let left = eigenvector(&act, lambda, scale);
                let weights: Vec<f64> = (0..n).map(|k| (right[k] * left[k]).norm()).collect();
                let total: f64 = weights.iter().sum::<f64>().max(f64::MIN_POSITIVE);
                let mut participation: Vec<(&'static str, f64)> = Vec::new();
                for (k, w) in weights.iter().enumerate() {
                    let name = group(states[k]);
                    match participation.iter_mut().find(|(g, _)| *g == name) {
                        Some(entry) => entry.1 += w / total,
                        None => participation.push((name, w / total)),
                    }
                }
                participation.sort_by(|x, y| y.1.total_cmp(&x.1));
                let component = |state: usize| {
                    states
                        .iter()
                        .position(|&s| s == state)
                        .map_or(Complex::new(0.0, 0.0), |k| right[k])
                };
                // Left and right wheel heave in phase (hop) or opposite (tramp).
                let in_phase = |l: usize, r: usize| (component(l) * component(r).conj()).re >= 0.0;
                let kind = match participation[0].0 {
                    "heave" => ModeKind::BodyHeave,
                    "roll" => ModeKind::BodyRoll,
                    "pitch" => ModeKind::BodyPitch,
                    "front wheels" if in_phase(6, 7) => ModeKind::FrontWheelHop,
                    "front wheels" => ModeKind::FrontAxleTramp,
                    "rear wheels" if in_phase(8, 9) => ModeKind::RearWheelHop,
                    "rear wheels" => ModeKind::RearAxleTramp,
                    "speed" => ModeKind::Speed,
                    "actuators" => ModeKind::BarActuator,
                    _ => ModeKind::YawSideslip,
                };
                participation.retain(|(_, p)| *p >= 0.01);
                let magnitude = lambda.norm();
                Mode {
                    kind,
                    real: lambda.re,
                    imag: lambda.im,
                    natural_frequency_hz: magnitude / std::f64::consts::TAU,
                    damping_ratio: if magnitude > 0.0 {
                        -lambda.re / magnitude
                    } else {
                        0.0
                    },
                    participation,
                    multiplicity: 1,
                }
            })
            .collect();
        modes.sort_by(|x, y| x.magnitude().total_cmp(&y.magnitude()));
        // A repeated eigenvalue: inverse iteration finds one vector of its eigenspace, so the
        // copies carry the same label; list it once.
        let mut merged: Vec<Mode> = Vec::with_capacity(modes.len());
        for m in modes {
            match merged.last_mut() {
                Some(last)
                    if last.kind == m.kind
                        && (last.real - m.real).hypot(last.imag - m.imag)
                            <= 1e-9 * m.magnitude().max(1.0) =>
                {
                    last.multiplicity += 1
                }
                _ => merged.push(m),
            }
        }
        Some(merged)
    }
}

/// An eigenvector of `a` for the eigenvalue `lambda` by inverse iteration, shifted off the
/// eigenvalue by 1e-10 of the matrix's scale so that the solve is regular; three iterations
/// from a start vector with no symmetry (so that it has a component along every mode).
fn eigenvector(
    a: &DMatrix<Complex<f64>>,
    lambda: Complex<f64>,
    scale: f64,
) -> DVector<Complex<f64>> {
    let n = a.nrows();
    let shift = lambda + Complex::new(1.0, 1.0) * (1e-10 * scale);
    let lu = (a - DMatrix::<Complex<f64>>::identity(n, n) * shift).lu();
    let mut v = DVector::from_fn(n, |k, _| {
        let t = (k as f64 + 1.0) * 0.618_033_988_749_895;
        Complex::new(t.fract() + 0.1, (1.7 * t).fract())
    });
    for _ in 0..3 {
        if let Some(next) = lu.solve(&v) {
            let norm = next.norm();
            if norm.is_finite() && norm > 0.0 {
                v = next / Complex::new(norm, 0.0);
            }
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{BarMode, VehicleParams};

    #[test]
    fn rk4_limits_on_the_axes() {
        // The textbook values: 2.7853 on the negative real axis, 2 sqrt 2 on the imaginary.
        assert!((rk4_stable_step(-1.0, 0.0) - RK4_STABLE_REAL).abs() < 1e-6);
        assert!((rk4_stable_step(-1e-12, 100.0) * 100.0 - 8f64.sqrt()).abs() < 1e-6);
        assert_eq!(rk4_stable_step(1.0, 1.0), f64::INFINITY);
        assert_eq!(rk4_stable_step(0.0, 0.0), f64::INFINITY);
    }

    #[test]
    fn the_jacobian_matches_the_rates_of_a_small_perturbation() {
        // A linear prediction of f at a perturbed state agrees with f to second order.
        let v = Vehicle::new(VehicleParams::paper());
        let x = State::straight(20.0);
        let u = Inputs::new(BarMode::Passive, 20.0);
        let lin = v.linearize(&x, &u);
        let mut dx = SVector::<f64, STATE_DIM>::zeros();
        dx[2] = 1e-4; // roll
        dx[6] = 1e-5; // FL wheel
        dx[15] = 1e-3; // vy
        let predicted = lin.rate + lin.a * dx;
        let actual = v
            .derivative(&State::from_vector(&(x.to_vector() + dx)), &u)
            .0
            .to_vector();
        let err = (predicted - actual).amax();
        assert!(err < 1e-6 * actual.amax(), "{err} of {}", actual.amax());
    }

    #[test]
    fn the_modes_at_rest_and_speed_are_all_labelled_once() {
        let v = Vehicle::new(VehicleParams::paper());
        let lin = v.linearize(&State::straight(20.0), &Inputs::new(BarMode::Active, 20.0));
        let modes = lin.modes().unwrap();
        for kind in [
            ModeKind::BodyHeave,
            ModeKind::BodyPitch,
            ModeKind::BodyRoll,
            ModeKind::FrontWheelHop,
            ModeKind::FrontAxleTramp,
            ModeKind::RearWheelHop,
            ModeKind::RearAxleTramp,
            ModeKind::Speed,
            ModeKind::BarActuator,
        ] {
            let n = modes.iter().filter(|m| m.kind == kind).count();
            assert_eq!(n, 1, "{kind:?} in {modes:#?}");
        }
        // Every mode decays at straight driving.
        assert!(modes.iter().all(|m| m.real < 0.0), "{modes:#?}");
        let rest = Vehicle::new(VehicleParams::paper())
            .linearize(&State::straight(0.0), &Inputs::new(BarMode::Active, 0.0))
            .ride_modes()
            .unwrap();
        // Seven oscillatory ride modes and the two actuators' shared lag.
        assert_eq!(rest.len(), 8, "{rest:#?}");
        assert_eq!(rest.iter().map(|m| m.multiplicity).sum::<usize>(), 9);
    }
}
