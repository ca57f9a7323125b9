//! The ranges the plant holds its operating values to, each defined once: the command line,
//! the config files, the test suites and the bus quantities all check against these.
//!
//! A range is written in the unit users write the value in (km/h, N m, s), since every check
//! happens at an edge where a value comes in; inside, the value is converted to SI once.

/// A closed range of valid values of one quantity, in `unit`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limit {
    /// Smallest valid value.
    pub min: f64,
    /// Largest valid value.
    pub max: f64,
    /// The unit of `min` and `max` (and of the values checked).
    pub unit: &'static str,
}

/// A value outside its [`Limit`]; the message gives the value and the range, for the caller to
/// prefix with the option or key it came from.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{value} {unit} is outside [{min}, {max}] {unit}", unit = .limit.unit, min = .limit.min, max = .limit.max)]
pub struct OutOfLimit {
    /// The range it broke.
    pub limit: Limit,
    /// The value.
    pub value: f64,
}

impl Limit {
    /// The range as a help text reads it: `1 to 200 km/h`.
    pub fn text(&self) -> String {
        format!("{} to {} {}", self.min, self.max, self.unit)
    }

    /// Whether `value` is finite and within the range.
    pub fn contains(&self, value: f64) -> bool {
        value.is_finite() && (self.min..=self.max).contains(&value)
    }

    /// `value` if [`contains`](Self::contains), else the error naming the range.
    pub fn check(&self, value: f64) -> Result<f64, OutOfLimit> {
        if self.contains(value) {
            Ok(value)
        } else {
            Err(OutOfLimit {
                limit: *self,
                value,
            })
        }
    }
}

/// The vehicle's speed to run at (a start speed, a case's speed, the bus set-point), km/h: from
/// 1 km/h (the model holds a car at rest through its low-speed blend, `low_speed.rs`, and the
/// bus set-point may also be 0 to stop) to 200 km/h \[ENG\], well above the 60-80 km/h of the
/// paper's cases and the standard manoeuvres (ISO 7401, FMVSS 126).
pub const SPEED_KMH: Limit = Limit {
    min: 1.0,
    max: 200.0,
    unit: "km/h",
};

/// The offline simulator's RK4 step, s: up to 10 ms (a 100 Hz step still resolves the body's
/// roll and heave modes, near 1-2 Hz, and `analyze` says where a vehicle's fastest mode would
/// not be stable), down to 10 us for convergence studies.
pub const MODEL_STEP_S: Limit = Limit {
    min: 1e-5,
    max: 0.01,
    unit: "s",
};

/// The real-time loop's period, s (the plant steps the model once per period): 0.1 ms (10 kHz,
/// about what a SCHED_FIFO loop holds on these machines, see the README's "In real time") to
/// 10 ms, the [`MODEL_STEP_S`] ceiling.
pub const LOOP_PERIOD_S: Limit = Limit {
    min: 1e-4,
    max: MODEL_STEP_S.max,
    unit: "s",
};

/// The length of an offline or ECU run on the command line (`simulate`, `reproduce`, `ecu`,
/// `bench`), s: one 1 ms step to an hour \[ENG\] (the offline outputs are kept in memory: an
/// hour at 1 ms is 3.6 million samples).
pub const RUN_DURATION_S: Limit = Limit {
    min: 0.001,
    max: 3600.0,
    unit: "s",
};

/// The length of one campaign case, s: one 1 ms step to 10 minutes \[ENG\] (a case's traces
/// are kept for its report; standard manoeuvres last 5-30 s).
pub const CASE_DURATION_S: Limit = Limit {
    min: 0.001,
    max: 600.0,
    unit: "s",
};

/// How long an ECU waits for the plant's first frame, s \[ENG\]: above 0, up to 10 minutes.
pub const CONNECT_TIMEOUT_S: Limit = Limit {
    min: 0.001,
    max: 600.0,
    unit: "s",
};

/// An active bar's torque command per axle, N m: +-3000 N m, a typical electromechanical
/// actuator's rating (hil-config/vehicle.toml `active_bar.torque_limit_nm`, which saturates the
/// delivered torque) and the DBC's BarTorqueFront/Rear range.
pub const BAR_TORQUE_NM: Limit = Limit {
    min: -3000.0,
    max: 3000.0,
    unit: "N m",
};

/// A road-wheel angle command, deg: +-40 deg \[ENG\], past any passenger car's steering lock
/// (about 35 deg at the inner wheel) and the DBC's RoadWheelAngle range.
pub const ROAD_WHEEL_ANGLE_DEG: Limit = Limit {
    min: -40.0,
    max: 40.0,
    unit: "deg",
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_value_outside_its_limit_is_named_with_the_range() {
        assert_eq!(SPEED_KMH.check(75.0), Ok(75.0));
        let e = SPEED_KMH.check(250.0).unwrap_err();
        assert_eq!(e.to_string(), "250 km/h is outside [1, 200] km/h");
        assert!(!MODEL_STEP_S.contains(f64::NAN));
        assert!(LOOP_PERIOD_S.contains(0.001) && !LOOP_PERIOD_S.contains(1e-5));
    }
}
