//! How one plant runs: its step, its start, its steering when the steering command goes quiet,
//! and its loop's answer to a late wake-up. `config::load_plant` reads them from a file
//! (`hil-config/plant.toml`, whose values are the defaults quoted here) and checks each against
//! the range quoted here.

use crate::model::BarMode;

/// What the plant does with the steering when STEER_CMD times out (`[commands] fallback`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SteerFallback {
    /// Keep the last valid road-wheel angle.
    HoldLast,
    /// Ramp the road-wheel angle to zero (the shipped file's choice, at 20 deg/s).
    RampToZero {
        /// Ramp rate, rad/s; in 0.1-1000 deg/s.
        rate: f64,
    },
}

/// What the plant's loop does after a late wake-up (`[loop] overrun` and `max_catch_up_s`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OverrunSetting {
    /// Run the missed steps back to back, at most `max_s` worth of them after one wake-up;
    /// beyond that skip the rest, re-anchor and raise RealTimeViolation (the shipped file's
    /// choice).
    CatchUp {
        /// Most model time caught up after one wake-up, s; in 0-10 s, default
        /// [`DEFAULT_MAX_CATCH_UP_S`].
        max_s: f64,
    },
    /// Skip the missed steps: model time falls behind wall time by them.
    Skip,
}

/// The catch-up bound when the file gives none: 50 ms (50 steps at 1 kHz).
pub const DEFAULT_MAX_CATCH_UP_S: f64 = 0.05;

/// Settings of one plant run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantSettings {
    /// Model step and loop period, s (`[loop] period_s`): default 0.001 (1 kHz), within
    /// [`crate::model::limits::LOOP_PERIOD_S`].
    pub dt: f64,
    /// Speed at start and after a reset, m/s (`[start] speed_kmh`): default 60 km/h, within
    /// [`crate::model::limits::SPEED_KMH`].
    pub speed: f64,
    /// Bar mode at start (`[start] bar`; PLANT_CTRL may change it): default passive.
    pub bar_mode: BarMode,
    /// Hold the speed (true, the paper's steady speed and the default) or coast
    /// (`[start] hold_speed`).
    pub hold_speed: bool,
    /// Steering while the steering command is timed out (the timeout itself is the bus
    /// profile's `timeout_s`): default a ramp to zero at 20 deg/s.
    pub steer_fallback: SteerFallback,
    /// What the loop does with the steps it woke too late for: default catch up, at most 50 ms.
    pub overrun: OverrunSetting,
}
