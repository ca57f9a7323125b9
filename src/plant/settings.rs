//! How the plant runs: step, start condition and command supervision.

use crate::model::BarMode;

/// What the plant does with the steering when STEER_CMD times out.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum SteerFallback {
    /// Keep the last valid road-wheel angle.
    HoldLast,
    /// Ramp the road-wheel angle to zero at `rate_dps` degrees per second.
    RampToZero {
        /// Ramp rate, deg/s.
        rate_dps: f64,
    },
}

/// Settings of one plant run (see `hil-config/plant.toml`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantSettings {
    /// Model step and loop period, s.
    pub dt: f64,
    /// Speed at start and after a reset, m/s.
    pub speed: f64,
    /// Bar mode at start (PLANT_CTRL may change it).
    pub bar_mode: BarMode,
    /// Hold the speed (true) or coast.
    pub hold_speed: bool,
    /// Steering while the steering command is timed out (the timeout itself is the bus
    /// profile's `timeout_s`).
    pub steer_fallback: SteerFallback,
}
