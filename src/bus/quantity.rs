//! The plant quantities a bus profile maps onto DBC signals, with fixed names and edge units.
//!
//! Names carry their unit (`roll_angle_deg`, `speed_kmh`): these are the values at the edge of
//! the plant, in the units a CAN database uses. They are converted to and from SI once: a
//! received command by the receive pass ([`super::supervision::Commands`]), an output when the
//! plant fills a [`Values`] array; everything inside stays SI and radians.

use crate::model::limits::{BAR_TORQUE_NM, ROAD_WHEEL_ANGLE_DEG, SPEED_KMH};
use crate::model::quantities::Physical;

/// How a quantity is written to its signal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A physical value: saturated to what the signal can hold.
    Value,
    /// A whole number that wraps in the signal's bits (tick counter, counter echo).
    Wrapping,
    /// A code (enum value or flag): saturated like a value, read back as the nearest integer.
    Code,
}

macro_rules! catalogue {
    ($(#[$doc:meta])* $name:ident { $($(#[$vdoc:meta])* $var:ident = $key:literal, $unit:literal, $kind:ident, $lo:expr, $hi:expr;)* }) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum $name { $($(#[$vdoc])* $var,)* }

        impl $name {
            /// Every quantity, in catalogue order (the order of [`Values`]).
            pub const ALL: &'static [Self] = &[$(Self::$var,)*];
            /// How many there are.
            pub const COUNT: usize = Self::ALL.len();

            /// The name a bus profile uses.
            pub fn name(self) -> &'static str {
                match self { $(Self::$var => $key,)* }
            }

            /// The unit of the value (as a DBC would write it; empty for ratios and codes).
            pub fn unit(self) -> &'static str {
                match self { $(Self::$var => $unit,)* }
            }

            /// How it is written to a signal.
            pub fn kind(self) -> Kind {
                match self { $(Self::$var => Kind::$kind,)* }
            }

            /// The range the plant can produce or accept, in the quantity's unit (a signal that
            /// cannot carry all of it clips, and `rollplant bus check` warns).
            pub fn range(self) -> (f64, f64) {
                match self { $(Self::$var => ($lo, $hi),)* }
            }

            /// Looks a quantity up by its profile name.
            pub fn from_name(name: &str) -> Option<Self> {
                Self::ALL.iter().copied().find(|q| q.name() == name)
            }

            /// Index into a [`Values`] array.
            pub fn index(self) -> usize {
                self as usize
            }
        }
    };
}

catalogue! {
    /// What the ECU sends the plant.
    Input {
        /// Mean road-wheel angle, deg, positive to the left (map a steering-wheel angle with
        /// `factor` = 1 / steering ratio).
        RoadWheelAngle = "road_wheel_angle_deg", "deg", Value, ROAD_WHEEL_ANGLE_DEG.min, ROAD_WHEEL_ANGLE_DEG.max;
        /// Front active-bar actuator torque, N m.
        BarTorqueFront = "bar_torque_front_nm", "N m", Value, BAR_TORQUE_NM.min, BAR_TORQUE_NM.max;
        /// Rear active-bar actuator torque, N m.
        BarTorqueRear = "bar_torque_rear_nm", "N m", Value, BAR_TORQUE_NM.min, BAR_TORQUE_NM.max;
        /// Longitudinal speed set-point, km/h (0: stop).
        SpeedSetpoint = "speed_setpoint_kmh", "km/h", Value, 0.0, SPEED_KMH.max;
        /// Run command: 0 Pause, 1 Run, 2 Reset.
        RunCommand = "run_command", "", Code, 0.0, 2.0;
        /// Bar mode: 0 None, 1 Passive, 2 Active.
        BarMode = "bar_mode", "", Code, 0.0, 2.0;
    }
}

catalogue! {
    /// What the plant publishes. Every value describes the instant of the frame's tick.
    Output {
        /// Body roll angle, deg, positive with the left side up (ISO 8855).
        RollAngle = "roll_angle_deg", "deg", Value, -90.0, 90.0;
        /// Roll rate, deg/s.
        RollRate = "roll_rate_dps", "deg/s", Value, -300.0, 300.0;
        /// Lateral acceleration at the centre of gravity, m/s^2, positive to the left.
        LateralAccel = "lateral_accel_mps2", "m/s2", Value, -15.0, 15.0;
        /// Longitudinal acceleration at the centre of gravity, m/s^2.
        LongitudinalAccel = "longitudinal_accel_mps2", "m/s2", Value, -15.0, 15.0;
        /// Yaw rate, deg/s, positive to the left.
        YawRate = "yaw_rate_dps", "deg/s", Value, -100.0, 100.0;
        /// Yaw angle, deg.
        YawAngle = "yaw_angle_deg", "deg", Value, -36000.0, 36000.0;
        /// Sideslip angle at the centre of gravity, deg.
        Sideslip = "sideslip_deg", "deg", Value, -90.0, 90.0;
        /// Speed over ground, km/h.
        Speed = "speed_kmh", "km/h", Value, 0.0, 250.0;
        /// Body pitch angle, deg (the model's sign: positive nose up).
        PitchAngle = "pitch_deg", "deg", Value, -30.0, 30.0;
        /// Pitch rate, deg/s.
        PitchRate = "pitch_rate_dps", "deg/s", Value, -200.0, 200.0;
        /// Body heave at the centre of gravity, m, positive up.
        Heave = "heave_m", "m", Value, -0.5, 0.5;
        /// Vertical tyre load front left, N.
        WheelLoadFl = "wheel_load_fl_n", "N", Value, 0.0, 30000.0;
        /// Vertical tyre load front right, N.
        WheelLoadFr = "wheel_load_fr_n", "N", Value, 0.0, 30000.0;
        /// Vertical tyre load rear left, N.
        WheelLoadRl = "wheel_load_rl_n", "N", Value, 0.0, 30000.0;
        /// Vertical tyre load rear right, N.
        WheelLoadRr = "wheel_load_rr_n", "N", Value, 0.0, 30000.0;
        /// Wheel-centre speed front left, km/h (from the corner velocity).
        WheelSpeedFl = "wheel_speed_fl_kmh", "km/h", Value, 0.0, 250.0;
        /// Wheel-centre speed front right, km/h.
        WheelSpeedFr = "wheel_speed_fr_kmh", "km/h", Value, 0.0, 250.0;
        /// Wheel-centre speed rear left, km/h.
        WheelSpeedRl = "wheel_speed_rl_kmh", "km/h", Value, 0.0, 250.0;
        /// Wheel-centre speed rear right, km/h.
        WheelSpeedRr = "wheel_speed_rr_kmh", "km/h", Value, 0.0, 250.0;
        /// Road-wheel angle applied, deg.
        RoadWheelAngle = "road_wheel_angle_deg", "deg", Value, -40.0, 40.0;
        /// Steering-wheel angle, deg: the road-wheel angle times the profile's `steering_ratio`.
        SteeringWheelAngle = "steering_wheel_angle_deg", "deg", Value, -720.0, 720.0;
        /// Ground position X of the centre of gravity, m (forward at the start).
        PositionX = "position_x_m", "m", Value, -1e6, 1e6;
        /// Ground position Y, m (left at the start).
        PositionY = "position_y_m", "m", Value, -1e6, 1e6;
        /// Front bar force at the wheel, N.
        BarForceFront = "bar_force_front_n", "N", Value, -30000.0, 30000.0;
        /// Rear bar force at the wheel, N.
        BarForceRear = "bar_force_rear_n", "N", Value, -30000.0, 30000.0;
        /// Front active-bar torque delivered, N m.
        BarTorqueFront = "bar_torque_front_nm", "N m", Value, BAR_TORQUE_NM.min, BAR_TORQUE_NM.max;
        /// Rear active-bar torque delivered, N m.
        BarTorqueRear = "bar_torque_rear_nm", "N m", Value, BAR_TORQUE_NM.min, BAR_TORQUE_NM.max;
        /// Front load transfer ratio (right - left) / (right + left), -1..1.
        LoadTransferFront = "load_transfer_front", "", Value, -1.0, 1.0;
        /// Rear load transfer ratio, -1..1.
        LoadTransferRear = "load_transfer_rear", "", Value, -1.0, 1.0;
        /// Loop ticks since start (wraps in the signal's bits).
        TickCounter = "tick_counter", "", Wrapping, 0.0, 1.8e19;
        /// Counter of the last accepted road-wheel-angle command (wraps in the signal's bits;
        /// 15 before the first), for round-trip timing.
        SteerCounterEcho = "steer_counter_echo", "", Wrapping, 0.0, 15.0;
        /// Plant mode: 0 Idle, 1 Running, 2 Paused, 3 Faulted.
        Mode = "mode", "", Code, 0.0, 3.0;
        /// Ticks of the status window that started more than a period late.
        OverrunCount = "overrun_count", "", Value, 0.0, 100.0;
        /// Worst wake-up lateness of the status window, us.
        WorstLatenessUs = "worst_lateness_us", "us", Value, 0.0, 65535.0;
        /// Every fault bit of the window as one word (bit k as in the fault list below).
        FaultBits = "fault_bits", "", Code, 0.0, 1048575.0;
        /// Fault: a required command timed out.
        FaultCommandTimeout = "fault_command_timeout", "", Code, 0.0, 1.0;
        /// Fault: a protected command had a wrong checksum.
        FaultBadChecksum = "fault_bad_checksum", "", Code, 0.0, 1.0;
        /// Fault: a protected command's counter jumped.
        FaultCounterJump = "fault_counter_jump", "", Code, 0.0, 1.0;
        /// Fault: a protected command's counter repeated.
        FaultCounterFrozen = "fault_counter_frozen", "", Code, 0.0, 1.0;
        /// Fault: a command value was outside its range.
        FaultOutOfRange = "fault_out_of_range", "", Code, 0.0, 1.0;
        /// Fault: a command had the wrong length.
        FaultBadDlc = "fault_bad_dlc", "", Code, 0.0, 1.0;
        /// Fault: a frame with an identifier the plant does not read arrived.
        FaultUnknownId = "fault_unknown_id", "", Code, 0.0, 1.0;
        /// Fault: a command arrived faster than its flood limit.
        FaultFlood = "fault_flood", "", Code, 0.0, 1.0;
        /// Fault: the transport reported an error frame.
        FaultErrorFrame = "fault_error_frame", "", Code, 0.0, 1.0;
        /// Fault: a wheel lifted off.
        FaultWheelLiftOff = "fault_wheel_lift_off", "", Code, 0.0, 1.0;
        /// Fault: both wheels of one side lifted.
        FaultRollover = "fault_rollover", "", Code, 0.0, 1.0;
        /// Fault: the model state became NaN or infinite.
        FaultNonFiniteState = "fault_non_finite_state", "", Code, 0.0, 1.0;
        /// Fault: the plant skipped steps beyond its catch-up bound (model time lags).
        FaultRealTimeViolation = "fault_real_time_violation", "", Code, 0.0, 1.0;
        /// Fault: a frame with one of the plant's own output identifiers came from elsewhere.
        FaultBusConflict = "fault_bus_conflict", "", Code, 0.0, 1.0;
        /// Fault: writing a log failed.
        FaultLogWriteError = "fault_log_write_error", "", Code, 0.0, 1.0;
        /// Fault: the interface was lost (gone, down or bus-off).
        FaultBusLost = "fault_bus_lost", "", Code, 0.0, 1.0;
        /// Fault: the kernel dropped received frames (receive queue full).
        FaultRxOverflow = "fault_rx_overflow", "", Code, 0.0, 1.0;
        /// Fault: a fault injected on purpose was active.
        FaultInjectedFault = "fault_injected_fault", "", Code, 0.0, 1.0;
        /// Fault: one of the ECU's own messages (`[ecu]`) was missing for its timeout.
        FaultEcuMessageMissing = "fault_ecu_message_missing", "", Code, 0.0, 1.0;
        /// Fault: a frame of one of the ECU's own messages was rejected.
        FaultEcuMessageInvalid = "fault_ecu_message_invalid", "", Code, 0.0, 1.0;
        /// Steps of the status window run back to back to catch up with wall time.
        CaughtUpSteps = "caught_up_steps", "", Value, 0.0, 65535.0;
        /// Frames the kernel dropped in the status window (receive queue full).
        RxDrops = "rx_drops", "", Value, 0.0, 65535.0;
    }
}

/// How an output's edge unit is had from its SI value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Edge {
    /// The same unit (m, N, m/s^2, ratios).
    Same,
    /// Radians to degrees (and rad/s to deg/s).
    Degrees,
    /// m/s to km/h.
    Kmh,
}

impl Edge {
    /// The edge value of the SI value `x`.
    pub fn from_si(self, x: f64) -> f64 {
        match self {
            Self::Same => x,
            Self::Degrees => x.to_degrees(),
            Self::Kmh => x * 3.6,
        }
    }
}

impl Output {
    /// The model's physical quantity this output publishes, and how its edge unit is had from
    /// SI; `None` for the plant's status, counters and fault bits, and for the steering-wheel
    /// angle (the road-wheel angle times the bus profile's `steering_ratio`, a bus-side scaling).
    pub fn physical(self) -> Option<(Physical, Edge)> {
        use Edge::{Degrees, Kmh, Same};
        use Physical as P;
        Some(match self {
            Self::RollAngle => (P::Roll, Degrees),
            Self::RollRate => (P::RollRate, Degrees),
            Self::LateralAccel => (P::LateralAccel, Same),
            Self::LongitudinalAccel => (P::LongitudinalAccel, Same),
            Self::YawRate => (P::YawRate, Degrees),
            Self::YawAngle => (P::Yaw, Degrees),
            Self::Sideslip => (P::Sideslip, Degrees),
            Self::Speed => (P::Speed, Kmh),
            Self::PitchAngle => (P::Pitch, Degrees),
            Self::PitchRate => (P::PitchRate, Degrees),
            Self::Heave => (P::Heave, Same),
            Self::WheelLoadFl => (P::WheelLoadFl, Same),
            Self::WheelLoadFr => (P::WheelLoadFr, Same),
            Self::WheelLoadRl => (P::WheelLoadRl, Same),
            Self::WheelLoadRr => (P::WheelLoadRr, Same),
            Self::WheelSpeedFl => (P::WheelSpeedFl, Kmh),
            Self::WheelSpeedFr => (P::WheelSpeedFr, Kmh),
            Self::WheelSpeedRl => (P::WheelSpeedRl, Kmh),
            Self::WheelSpeedRr => (P::WheelSpeedRr, Kmh),
            Self::RoadWheelAngle => (P::RoadWheelAngle, Degrees),
            Self::PositionX => (P::PositionX, Same),
            Self::PositionY => (P::PositionY, Same),
            Self::BarForceFront => (P::BarForceFront, Same),
            Self::BarForceRear => (P::BarForceRear, Same),
            Self::BarTorqueFront => (P::BarTorqueFront, Same),
            Self::BarTorqueRear => (P::BarTorqueRear, Same),
            Self::LoadTransferFront => (P::LoadTransferFront, Same),
            Self::LoadTransferRear => (P::LoadTransferRear, Same),
            _ => return None,
        })
    }

    /// The fault-bit outputs in the order of [`crate::bus::FaultBits::NAMED`].
    pub const FAULTS: [Self; 20] = [
        Self::FaultCommandTimeout,
        Self::FaultBadChecksum,
        Self::FaultCounterJump,
        Self::FaultCounterFrozen,
        Self::FaultOutOfRange,
        Self::FaultBadDlc,
        Self::FaultUnknownId,
        Self::FaultFlood,
        Self::FaultErrorFrame,
        Self::FaultWheelLiftOff,
        Self::FaultRollover,
        Self::FaultNonFiniteState,
        Self::FaultRealTimeViolation,
        Self::FaultBusConflict,
        Self::FaultLogWriteError,
        Self::FaultBusLost,
        Self::FaultRxOverflow,
        Self::FaultInjectedFault,
        Self::FaultEcuMessageMissing,
        Self::FaultEcuMessageInvalid,
    ];

    /// The four wheel loads, FL FR RL RR.
    pub const WHEEL_LOADS: [Self; 4] = [
        Self::WheelLoadFl,
        Self::WheelLoadFr,
        Self::WheelLoadRl,
        Self::WheelLoadRr,
    ];

    /// The four wheel speeds, FL FR RL RR.
    pub const WHEEL_SPEEDS: [Self; 4] = [
        Self::WheelSpeedFl,
        Self::WheelSpeedFr,
        Self::WheelSpeedRl,
        Self::WheelSpeedRr,
    ];
}

/// One value per quantity of `Q`, in its edge unit; NaN where no value is known.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Values<const N: usize>(pub [f64; N]);

/// Input values, indexed by [`Input::index`].
pub type InputValues = Values<{ Input::COUNT }>;

/// Output values, indexed by [`Output::index`].
pub type OutputValues = Values<{ Output::COUNT }>;

impl<const N: usize> Default for Values<N> {
    fn default() -> Self {
        Self([f64::NAN; N])
    }
}

impl InputValues {
    /// The value of `q` (NaN if unknown).
    pub fn get(&self, q: Input) -> f64 {
        self.0[q.index()]
    }

    /// Sets the value of `q`.
    pub fn set(&mut self, q: Input, v: f64) {
        self.0[q.index()] = v;
    }
}

impl OutputValues {
    /// The value of `q` (NaN if unknown).
    pub fn get(&self, q: Output) -> f64 {
        self.0[q.index()]
    }

    /// Sets the value of `q`.
    pub fn set(&mut self, q: Output, v: f64) {
        self.0[q.index()] = v;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_round_trip() {
        for q in Output::ALL {
            assert_eq!(Output::from_name(q.name()), Some(*q));
            assert_eq!(Output::ALL[q.index()], *q);
        }
        for q in Input::ALL {
            assert_eq!(Input::from_name(q.name()), Some(*q));
        }
        assert_eq!(Output::from_name("roll_angle"), None);
        for (bit, (_, name)) in Output::FAULTS.iter().zip(crate::bus::FaultBits::NAMED) {
            let snake: String = name
                .chars()
                .flat_map(|c| {
                    if c.is_uppercase() {
                        vec!['_', c.to_ascii_lowercase()]
                    } else {
                        vec![c]
                    }
                })
                .collect();
            assert_eq!(bit.name(), format!("fault{snake}"));
        }
    }
}
