//! What goes into the model each step and what comes out.

/// Which stabilizer bar the car has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BarMode {
    /// No stabilizer bar.
    None,
    /// The passive bar of eq. (3).
    #[default]
    Passive,
    /// The passive bar plus the active actuator's commanded torque (a rotary actuator between the
    /// bar halves: locked it is the passive bar, driven it adds torque).
    Active,
}

impl BarMode {
    /// The bar as a report names it: "no bar", "passive bar", "active bar".
    pub fn label(self) -> &'static str {
        match self {
            Self::None => "no bar",
            Self::Passive => "passive bar",
            Self::Active => "active bar",
        }
    }
}

/// How the car's speed is governed; the paper drives at a steady speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Drive {
    /// An ideal drive holds the speed at a set-point, m/s, reaching a new set-point with the
    /// `[speed_hold]` time constant and acceleration limit.
    Hold(f64),
    /// No drive force: the car coasts and the tires' lateral forces slow it.
    Coast,
}

/// The plant's inputs, held constant over one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inputs {
    /// Road-wheel angle of both front wheels, rad, positive to the left.
    pub road_wheel_angle: f64,
    /// Active-bar torque command per axle (front, rear), N m, positive in the positive roll sense;
    /// used in [`BarMode::Active`] only, limited to the actuator's torque limit.
    pub bar_torque_cmd: [f64; 2],
    /// Which stabilizer bar the car has.
    pub bar_mode: BarMode,
    /// Speed governing.
    pub drive: Drive,
}

impl Inputs {
    /// Straight ahead with the given bar at a held speed, m/s.
    pub fn new(bar_mode: BarMode, speed: f64) -> Self {
        Self {
            road_wheel_angle: 0.0,
            bar_torque_cmd: [0.0; 2],
            bar_mode,
            drive: Drive::Hold(speed),
        }
    }
}

/// The vehicle's observable state at one instant, in SI units.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Outputs {
    /// Body roll angle, rad, positive with the left side up.
    pub roll: f64,
    /// Roll rate, rad/s.
    pub roll_rate: f64,
    /// Body pitch angle, rad, positive nose up.
    pub pitch: f64,
    /// Pitch rate, rad/s.
    pub pitch_rate: f64,
    /// Body heave at the CG, m, positive up.
    pub heave: f64,
    /// Lateral acceleration of the CG in the road plane, dv_y/dt + r v_x, m/s^2, positive left.
    pub lateral_accel: f64,
    /// Longitudinal acceleration of the CG, dv_x/dt - r v_y, m/s^2.
    pub longitudinal_accel: f64,
    /// Speed over ground, m/s.
    pub speed: f64,
    /// Sideslip angle beta = atan(v_y / v_x), rad.
    pub sideslip: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate: f64,
    /// Yaw angle, rad.
    pub yaw: f64,
    /// Ground position X, m.
    pub x: f64,
    /// Ground position Y, m.
    pub y: f64,
    /// Vertical tire load per wheel (FL, FR, RL, RR), N; never negative.
    pub wheel_load: [f64; 4],
    /// Load transfer ratio per axle (front, rear), (F_right - F_left) / (F_right + F_left): the
    /// rollover index R, +-1 when a wheel lifts; positive when load moves right (a left turn).
    pub load_transfer_ratio: [f64; 2],
    /// Passive bar force at the wheel per axle, N (F_S of the left-right difference and the
    /// suspension-relative readings; in the per-wheel reading, half the right minus left wheel
    /// force).
    pub bar_force: [f64; 2],
    /// Torque delivered by the active bar per axle, N m.
    pub bar_torque: [f64; 2],
    /// Road-wheel angle applied, rad.
    pub road_wheel_angle: f64,
    /// Body heave acceleration at the CG, m/s^2, positive up.
    pub heave_accel: f64,
    /// Body roll acceleration, rad/s^2.
    pub roll_accel: f64,
    /// Body pitch acceleration, rad/s^2.
    pub pitch_accel: f64,
    /// Distance the CG has travelled along its path, m.
    pub distance: f64,
    /// Road height r_ij under each wheel (FL, FR, RL, RR), m, up from the road's start level.
    pub road_height: [f64; 4],
    /// Friction under each wheel as a fraction of the tire data's own surface (1 on the flat,
    /// dry road).
    pub road_mu: [f64; 4],
}

impl Outputs {
    /// True for each wheel that has left the road (zero vertical load).
    pub fn wheel_lifted(&self) -> [bool; 4] {
        self.wheel_load.map(|f| f <= 0.0)
    }

    /// Both wheels of one side off the road (a two-wheel lift, which a car can recover from).
    pub fn two_wheel_lift(&self) -> bool {
        let l = self.wheel_lifted();
        (l[0] && l[2]) || (l[1] && l[3])
    }

    /// The roll angle is past `limit` (rad, the vehicle's `rollover_roll_deg`): the car has
    /// rolled over.
    pub fn rolled_over(&self, limit: f64) -> bool {
        self.roll.abs() > limit
    }
}
