//! The model's state vector, with named fields.
//!
//! Axes (ISO 8855): x forward, y left, z up. Wheels are indexed FL, FR, RL, RR (the paper's
//! 11, 12, 21, 22). All displacements are measured from static equilibrium.

/// Wheel order in every per-wheel array: front-left, front-right, rear-left, rear-right.
pub const WHEEL_NAMES: [&str; 4] = ["FL", "FR", "RL", "RR"];

/// The 22 states of the vehicle: 7-DOF ride, 3-DOF planar motion, position, active-bar torque.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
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
        let arr4 = |a: [f64; 4], b: [f64; 4]| std::array::from_fn(|k| a[k] + h * b[k]);
        State {
            heave: self.heave + h * rate.heave,
            heave_rate: self.heave_rate + h * rate.heave_rate,
            roll: self.roll + h * rate.roll,
            roll_rate: self.roll_rate + h * rate.roll_rate,
            pitch: self.pitch + h * rate.pitch,
            pitch_rate: self.pitch_rate + h * rate.pitch_rate,
            wheel_heave: arr4(self.wheel_heave, rate.wheel_heave),
            wheel_heave_rate: arr4(self.wheel_heave_rate, rate.wheel_heave_rate),
            vx: self.vx + h * rate.vx,
            vy: self.vy + h * rate.vy,
            yaw_rate: self.yaw_rate + h * rate.yaw_rate,
            yaw: self.yaw + h * rate.yaw,
            x: self.x + h * rate.x,
            y: self.y + h * rate.y,
            bar_torque: [
                self.bar_torque[0] + h * rate.bar_torque[0],
                self.bar_torque[1] + h * rate.bar_torque[1],
            ],
        }
    }

    /// Every state value with its name, in a fixed order (for finiteness checks and hashing).
    pub fn named_values(&self) -> [(&'static str, f64); 22] {
        let (w, r) = (self.wheel_heave, self.wheel_heave_rate);
        [
            ("heave", self.heave),
            ("heave_rate", self.heave_rate),
            ("roll", self.roll),
            ("roll_rate", self.roll_rate),
            ("pitch", self.pitch),
            ("pitch_rate", self.pitch_rate),
            ("wheel_heave_fl", w[0]),
            ("wheel_heave_fr", w[1]),
            ("wheel_heave_rl", w[2]),
            ("wheel_heave_rr", w[3]),
            ("wheel_heave_rate_fl", r[0]),
            ("wheel_heave_rate_fr", r[1]),
            ("wheel_heave_rate_rl", r[2]),
            ("wheel_heave_rate_rr", r[3]),
            ("vx", self.vx),
            ("vy", self.vy),
            ("yaw_rate", self.yaw_rate),
            ("yaw", self.yaw),
            ("x", self.x),
            ("y", self.y),
            ("bar_torque_front", self.bar_torque[0]),
            ("bar_torque_rear", self.bar_torque[1]),
        ]
    }

    /// The name of the first state that is NaN or infinite, if any.
    pub fn first_non_finite(&self) -> Option<&'static str> {
        self.named_values()
            .into_iter()
            .find(|(_, v)| !v.is_finite())
            .map(|(name, _)| name)
    }
}
