//! The active stabilizer bar ECU's control law: counter-roll torque from the roll angle and rate
//! the plant reports, split between the axles.
//!
//! PID on the roll angle with the derivative taken from the measured roll rate (no
//! differentiation of a quantised signal), the total limited so that neither axle exceeds its
//! torque limit, and conditional integration as anti-windup: the integral only grows while the
//! output is not saturated. Positive roll (left side up) asks for negative torque (the model's
//! and the DBC's sign: positive bar torque lifts the left side).

/// Which control law the ECU runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Controller {
    /// Steering only; with the active bar, ABAR_CMD carries zero torque (the actuator locked).
    #[default]
    None,
    /// The active-bar PID of `hil-config/ecu.toml`.
    Pid,
}

/// Gains and limits of the active-bar PID, in SI units. `config::load_ecu` reads them from a file
/// (`hil-config/ecu.toml`, in per-degree units; its values, chosen with `cargo run --release
/// --example tune_active_bar` on paper-fig5 at 75 km/h, are the defaults quoted here).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidSettings {
    /// Proportional gain on the roll angle, N m/rad: default 600 N m/deg, within 0-1e5 N m/deg.
    pub kp: f64,
    /// Integral gain on the roll angle, N m/(rad s): default 1000 N m/(deg s), within 0-1e5.
    pub ki: f64,
    /// Derivative gain on the roll rate, N m s/rad: default 50 N m s/deg, within 0-1e4.
    pub kd: f64,
    /// Largest torque command per axle, N m: default 3000, within
    /// [`crate::model::limits::BAR_TORQUE_NM`] (the DBC's BarTorque range and the actuator's
    /// limit).
    pub torque_limit_nm: f64,
    /// Share of the total counter-roll torque put on the front axle, 0..1: default 0.6.
    pub front_share: f64,
}

/// The PID's state: the integral of the roll angle, rad s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActiveBarPid {
    settings: PidSettings,
    integral: f64,
}

impl ActiveBarPid {
    /// A controller at rest.
    pub fn new(settings: PidSettings) -> Self {
        Self {
            settings,
            integral: 0.0,
        }
    }

    /// The largest total torque that keeps each axle within its limit, N m.
    pub fn total_limit(&self) -> f64 {
        let s = &self.settings;
        s.torque_limit_nm / s.front_share.max(1.0 - s.front_share)
    }

    /// One update `dt` seconds after the last, from roll angle (rad) and rate (rad/s): the torque
    /// command per axle (front, rear), N m. Non-finite inputs give zero torque and leave the
    /// integral alone.
    pub fn update(&mut self, roll: f64, roll_rate: f64, dt: f64) -> [f64; 2] {
        if !(roll.is_finite() && roll_rate.is_finite() && dt.is_finite() && dt > 0.0) {
            return [0.0; 2];
        }
        let s = self.settings;
        let limit = self.total_limit();
        let integral = self.integral + roll * dt;
        let wanted = -(s.kp * roll + s.ki * integral + s.kd * roll_rate);
        let total = wanted.clamp(-limit, limit);
        if total == wanted {
            self.integral = integral;
        }
        [total * s.front_share, total * (1.0 - s.front_share)]
    }
}

/// The PID behind its fail-safe, as both ECU roles run it: fed each ROLL_STATE as it arrives
/// ([`GuardedPid::roll`]) and asked for torque once per ABAR_CMD period
/// ([`GuardedPid::torque`]). When ROLL_STATE has been silent for longer than the timeout (or
/// before the first one) it commands zero torque, so that the bar acts passively, and it restarts
/// the PID from rest: the integral of a stale roll is wrong. No timeout: no fail-safe (a weak ECU
/// that keeps controlling on the last roll it read).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuardedPid {
    settings: PidSettings,
    pid: ActiveBarPid,
    /// The latest roll angle (rad) and rate (rad/s).
    roll: (f64, f64),
    /// A roll arrived since the last torque.
    fresh: bool,
    /// Time since the last roll, ns; `None` before the first.
    silent_ns: Option<u64>,
    timeout_ns: Option<u64>,
    fail_safe: bool,
    fail_safe_entries: u64,
}

impl GuardedPid {
    /// A controller at rest, with the fail-safe's timeout, s (`None`: none).
    pub fn new(settings: PidSettings, roll_timeout_s: Option<f64>) -> Self {
        Self {
            settings,
            pid: ActiveBarPid::new(settings),
            roll: (0.0, 0.0),
            fresh: false,
            silent_ns: None,
            timeout_ns: roll_timeout_s.map(|t| (t * 1e9).round() as u64),
            fail_safe: false,
            fail_safe_entries: 0,
        }
    }

    /// A ROLL_STATE arrived: roll angle, rad, and rate, rad/s (a rate the frame does not carry,
    /// NaN, reads 0).
    pub fn roll(&mut self, angle: f64, rate: f64) {
        self.roll = (angle, if rate.is_nan() { 0.0 } else { rate });
        self.fresh = true;
    }

    /// Restarts the PID from rest (the plant was reset).
    pub fn restart(&mut self) {
        self.pid = ActiveBarPid::new(self.settings);
    }

    /// The torque per axle (front, rear), N m, for the period of `dt` s since the last call;
    /// zero while the plant is not `running` or the roll is stale.
    pub fn torque(&mut self, dt: f64, running: bool) -> [f64; 2] {
        let dt_ns = (dt * 1e9).round() as u64;
        self.silent_ns = match (self.fresh, self.silent_ns) {
            (true, _) => Some(0),
            (false, Some(n)) => Some(n.saturating_add(dt_ns)),
            (false, None) => None,
        };
        self.fresh = false;
        let stale = match (self.silent_ns, self.timeout_ns) {
            (None, _) => true,
            (Some(n), Some(limit)) => n > limit,
            (Some(_), None) => false,
        };
        if stale && !self.fail_safe {
            self.fail_safe_entries += u64::from(self.silent_ns.is_some());
            self.restart();
        }
        self.fail_safe = stale;
        if stale || !running {
            [0.0; 2]
        } else {
            self.pid.update(self.roll.0, self.roll.1, dt)
        }
    }

    /// Times the fail-safe took over after a ROLL_STATE had arrived.
    pub fn fail_safe_entries(&self) -> u64 {
        self.fail_safe_entries
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pid() -> ActiveBarPid {
        ActiveBarPid::new(PidSettings {
            kp: 20_000.0,
            ki: 10_000.0,
            kd: 1_000.0,
            torque_limit_nm: 3000.0,
            front_share: 0.6,
        })
    }

    #[test]
    fn counter_rolls_and_splits_by_the_share() {
        let mut c = pid();
        let [f, r] = c.update(0.05, 0.0, 0.005);
        let total = -(20_000.0 * 0.05 + 10_000.0 * 0.05 * 0.005);
        assert!((f - 0.6 * total).abs() < 1e-9 && (r - 0.4 * total).abs() < 1e-9);
        assert!(f < 0.0, "left side up asks for negative torque");
        let [f, _] = c.update(0.0, 0.1, 0.005);
        assert!(f < 0.0, "roll rate alone is damped");
    }

    #[test]
    fn saturates_per_axle_and_does_not_wind_up() {
        let mut c = pid();
        assert!((c.total_limit() - 5000.0).abs() < 1e-9);
        for _ in 0..1000 {
            let [f, r] = c.update(1.0, 0.0, 0.005);
            assert!((f + 3000.0).abs() < 1e-9, "front at its limit: {f}");
            assert!(r.abs() <= 3000.0);
        }
        // Saturated all along, so the integral did not grow: back at zero roll the torque is
        // zero, not the integral of 5 s at 1 rad (which would hold the bar at its limit).
        assert_eq!(c.update(0.0, 0.0, 0.005), [0.0; 2]);
    }

    #[test]
    fn the_fail_safe_zeroes_the_torque_after_the_timeout_and_restarts_from_rest() {
        let settings = pid().settings;
        let mut g = GuardedPid::new(settings, Some(0.02));
        assert_eq!(g.torque(0.005, true), [0.0; 2], "no roll yet: fail-safe");
        g.roll(0.05, f64::NAN);
        let first = g.torque(0.005, true);
        assert!(first[0] < 0.0, "{first:?}");
        assert_eq!(g.fail_safe_entries(), 0, "the start is not an entry");
        // Silent for 20 ms: still controlling on the last roll; past 20 ms: zero.
        for _ in 0..4 {
            assert!(g.torque(0.005, true)[0] < first[0], "the integral grows");
        }
        assert_eq!(g.torque(0.005, true), [0.0; 2]);
        assert_eq!(g.fail_safe_entries(), 1);
        // Back: from rest, so the first torque equals the very first one.
        g.roll(0.05, 0.0);
        assert_eq!(g.torque(0.005, true), first);
        assert_eq!(g.torque(0.005, false), [0.0; 2], "not running");
        // Without a timeout it keeps going on the last roll.
        let mut weak = GuardedPid::new(settings, None);
        weak.roll(0.05, 0.0);
        for _ in 0..100 {
            assert!(weak.torque(0.005, true)[0] < 0.0);
        }
        assert_eq!(weak.fail_safe_entries(), 0);
    }

    #[test]
    fn non_finite_input_gives_zero_torque() {
        let mut c = pid();
        assert_eq!(c.update(f64::NAN, 0.0, 0.005), [0.0; 2]);
        assert_eq!(c.update(0.1, f64::INFINITY, 0.005), [0.0; 2]);
        assert_eq!(c.update(0.1, 0.0, 0.0), [0.0; 2]);
    }
}
