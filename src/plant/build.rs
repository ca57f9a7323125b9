//! Building the plant from its files, and what it reads off the bus.

use super::core::Plant;
use crate::bus::BusProfile;
use crate::can::transport::IdFilter;
use crate::config::OverrunSetting;
use crate::model::limits::SPEED_KMH;
use crate::model::{BarMode, Vehicle, VehicleParams};
use crate::rt::OverrunPolicy;
use std::sync::Arc;

/// Builds the plant the options describe, speaking `profile`.
pub fn plant_from(
    profile: Arc<BusProfile>,
    config: Option<&str>,
    vehicle: Option<&str>,
    speed_kmh: Option<f64>,
    bar: Option<BarMode>,
) -> anyhow::Result<Plant> {
    let mut settings = crate::config::load_plant(config)?;
    if let Some(v) = speed_kmh {
        settings.speed = SPEED_KMH
            .check(v)
            .map_err(|e| anyhow::anyhow!("--speed-kmh {e}"))?
            / 3.6;
    }
    if let Some(b) = bar {
        settings.bar_mode = b;
    }
    let params = match vehicle {
        Some(path) => crate::config::load_vehicle_for_step(path, settings.dt)?,
        None => VehicleParams::paper(),
    };
    Ok(Plant::new(Vehicle::new(params), profile, settings))
}

/// The IDs the plant reads: its profile's input messages, and FAULT_CTRL unless the profile
/// uses its identifier.
pub fn command_filter(profile: &BusProfile) -> IdFilter {
    let ids: Vec<_> = profile
        .inputs()
        .iter()
        .map(|m| m.id())
        .chain(fault_ctrl(profile))
        .collect();
    IdFilter::only(&ids)
}

fn fault_ctrl(profile: &BusProfile) -> Option<crate::can::CanId> {
    super::fault_ctrl::fault_ctrl_free(profile).then(super::fault_ctrl::fault_ctrl_id)
}

/// The plant's filter: its input IDs (the commands it reads) and its output IDs (a frame on one
/// of those that the plant did not send is a bus conflict; the transports never return the
/// plant's own frames).
pub fn plant_filter(profile: &BusProfile) -> IdFilter {
    let ids: Vec<_> = profile
        .inputs()
        .iter()
        .chain(profile.outputs())
        .map(|m| m.id())
        .chain(fault_ctrl(profile))
        .collect();
    IdFilter::only(&ids)
}

/// The loop's overrun policy for the plant's setting, with its bound in periods of `period_ns`.
pub fn overrun_policy(setting: OverrunSetting, period_ns: u64) -> OverrunPolicy {
    match setting {
        OverrunSetting::Skip => OverrunPolicy::Skip,
        OverrunSetting::CatchUp { max_s } => {
            OverrunPolicy::catch_up_for((max_s * 1e9).round() as u64, period_ns)
        }
    }
}
