//! The model's state vector, with named fields.
//!
//! Axes (ISO 8855): x forward, y left, z up. Wheels are indexed FL, FR, RL, RR (the paper's
//! 11, 12, 21, 22). All displacements are measured from static equilibrium.

use nalgebra::SVector;

/// Number of states, the length of [`State::to_vector`].
pub const STATE_DIM: usize = 23;

/// Wheel order in every per-wheel array: front-left, front-right, rear-left, rear-right.
pub const WHEEL_NAMES: [&str; 4] = ["FL", "FR", "RL", "RR"];

/// The names of [`State::named_values`] (and the rows of [`State::to_vector`]), in order.
pub const STATE_NAMES: [&str; STATE_DIM] = [
    "heave",
    "heave_rate",
    "roll",
    "roll_rate",
    "pitch",
    "pitch_rate",
    "wheel_heave_fl",
    "wheel_heave_fr",
    "wheel_heave_rl",
    "wheel_heave_rr",
    "wheel_heave_rate_fl",
    "wheel_heave_rate_fr",
    "wheel_heave_rate_rl",
    "wheel_heave_rate_rr",
    "vx",
    "vy",
    "yaw_rate",
    "yaw",
    "x",
    "y",
    "bar_torque_front",
    "bar_torque_rear",
    "distance",
];

/// The 23 states of the vehicle: 7-DOF ride, 3-DOF planar motion, position, active-bar torque
/// and the distance travelled (where the road is under the wheels).
///
/// `repr(C)`: the 23 values lie in declaration order, the order of [`State::named_values`], so
/// that the integrator's element-wise work compiles to a few vector operations.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct State {
    /// Body heave z at the CG, m, positive up.
    pub heave: f64,
    /// dz/dt, m/s.
    pub heave_rate: f64,
    /// Body roll phi, rad, positive with the left side up (ISO).
    pub roll: f64,
    /// dphi/dt, rad/s.
    pub roll_rate: f64,
    /// Body pitch theta, rad, positive nose up (the paper's eq. 1; ISO's pitch has the other sign).
    pub pitch: f64,
    /// dtheta/dt, rad/s.
    pub pitch_rate: f64,
    /// Unsprung-mass heave z_ij, m, positive up (tire compression is negative).
    pub wheel_heave: [f64; 4],
    /// dz_ij/dt, m/s.
    pub wheel_heave_rate: [f64; 4],
    /// Longitudinal velocity v_x in body axes, m/s.
    pub vx: f64,
    /// Lateral velocity v_y in body axes, m/s, positive to the left.
    pub vy: f64,
    /// Yaw rate r = dpsi/dt, rad/s, positive to the left.
    pub yaw_rate: f64,
    /// Yaw angle psi, rad.
    pub yaw: f64,
    /// Ground position X of the CG, m (eq. 6).
    pub x: f64,
    /// Ground position Y of the CG, m (eq. 6).
    pub y: f64,
    /// Torque delivered by the active bar actuator per axle (front, rear), N m, acting on the body
    /// in the positive roll sense.
    pub bar_torque: [f64; 2],
    /// Distance the CG has travelled along its path, m (the integral of the speed): the road
    /// under each wheel is read at this distance plus the wheel's offset from the CG.
    pub distance: f64,
}

impl State {
    /// Straight-line driving at `speed` (m/s) from static equilibrium.
    pub fn straight(speed: f64) -> Self {
        Self {
            vx: speed,
            ..Self::default()
        }
    }

    /// `self + h * rate`, field by field (the integrator's only operation on states).
    #[inline]
    pub fn add_scaled(&self, h: f64, rate: &State) -> State {
        let (a, b) = (self.values(), rate.values());
        let mut sum = [0.0; STATE_DIM];
        for k in 0..STATE_DIM {
            sum[k] = a[k] + h * b[k];
        }
        Self::from_values(sum)
    }

    /// Whether every value is finite (the integrator's check after each step; on failure,
    /// [`State::first_non_finite`] names the value).
    #[inline]
    pub fn is_finite(&self) -> bool {
        self.values().iter().fold(true, |ok, v| ok & v.is_finite())
    }

    /// The values in the order of [`State::named_values`].
    #[inline(always)]
    fn values(&self) -> [f64; STATE_DIM] {
        let (w, r) = (self.wheel_heave, self.wheel_heave_rate);
        [
            self.heave,
            self.heave_rate,
            self.roll,
            self.roll_rate,
            self.pitch,
            self.pitch_rate,
            w[0],
            w[1],
            w[2],
            w[3],
            r[0],
            r[1],
            r[2],
            r[3],
            self.vx,
            self.vy,
            self.yaw_rate,
            self.yaw,
            self.x,
            self.y,
            self.bar_torque[0],
            self.bar_torque[1],
            self.distance,
        ]
    }

    /// The inverse of [`State::values`].
    #[inline(always)]
    fn from_values(v: [f64; STATE_DIM]) -> Self {
        State {
            heave: v[0],
            heave_rate: v[1],
            roll: v[2],
            roll_rate: v[3],
            pitch: v[4],
            pitch_rate: v[5],
            wheel_heave: [v[6], v[7], v[8], v[9]],
            wheel_heave_rate: [v[10], v[11], v[12], v[13]],
            vx: v[14],
            vy: v[15],
            yaw_rate: v[16],
            yaw: v[17],
            x: v[18],
            y: v[19],
            bar_torque: [v[20], v[21]],
            distance: v[22],
        }
    }

    /// The state as a column vector, in the order of [`STATE_NAMES`] (for linear algebra; the
    /// step itself works on the named fields).
    pub fn to_vector(&self) -> SVector<f64, STATE_DIM> {
        SVector::from(self.values())
    }

    /// The inverse of [`State::to_vector`].
    pub fn from_vector(v: &SVector<f64, STATE_DIM>) -> Self {
        Self::from_values(std::array::from_fn(|k| v[k]))
    }

    /// Every state value with its name, in a fixed order (for finiteness checks and hashing).
    pub fn named_values(&self) -> [(&'static str, f64); STATE_DIM] {
        let v = self.values();
        std::array::from_fn(|k| (STATE_NAMES[k], v[k]))
    }

    /// The name of the first state that is NaN or infinite, if any.
    pub fn first_non_finite(&self) -> Option<&'static str> {
        self.named_values()
            .into_iter()
            .find(|(_, v)| !v.is_finite())
            .map(|(name, _)| name)
    }
}
