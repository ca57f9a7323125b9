//! The vehicle options the offline commands share (`simulate`, `reproduce`, `analyze`): the
//! parameter file, its default, and the step RK4 must be able to take.

use crate::model::limits::{MODEL_STEP_S, RUN_DURATION_S};
use crate::model::{Vehicle, VehicleParams};

/// The vehicle and the step.
#[derive(clap::Args)]
pub struct ModelArgs {
    /// Vehicle parameter file (default: the shipped hil-config/vehicle.toml).
    #[arg(long, value_name = "FILE")]
    pub vehicle: Option<String>,
    /// Integration step, s.
    #[arg(long, default_value_t = 0.001, value_name = "S",
          help = format!("Integration step, {}", MODEL_STEP_S.text()))]
    pub dt: f64,
}

impl ModelArgs {
    pub(super) fn vehicle(&self) -> anyhow::Result<Vehicle> {
        Ok(Vehicle::new(load_vehicle(
            self.vehicle.as_deref(),
            self.dt,
        )?))
    }
}

/// The shipped paper reading's name in reports.
pub(super) const DEFAULT_VEHICLE: &str = "hil-config/vehicle.toml";

/// The shipped physical-bar vehicle's name in reports.
pub(super) const PHYSICAL_VEHICLE: &str = "hil-config/vehicle-physical.toml";

/// The vehicle file at `path` (default: the embedded paper reading), refused if RK4 cannot
/// step it at `dt`.
pub(super) fn load_vehicle(path: Option<&str>, dt: f64) -> anyhow::Result<VehicleParams> {
    MODEL_STEP_S
        .check(dt)
        .map_err(|e| anyhow::anyhow!("--dt {e}"))?;
    Ok(match path {
        Some(path) => crate::config::load_vehicle_for_step(path, dt)?,
        None => {
            let p = VehicleParams::paper();
            crate::config::check_steppable(DEFAULT_VEHICLE, &p, dt)?;
            p
        }
    })
}

/// `d` if it is a run's duration rollplant takes ([`RUN_DURATION_S`]).
pub(super) fn check_duration(d: f64) -> anyhow::Result<f64> {
    RUN_DURATION_S
        .check(d)
        .map_err(|e| anyhow::anyhow!("--duration {e}"))
}
