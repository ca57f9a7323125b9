//! What the plant reads off the bus, and its loop's overrun policy.

use super::settings::OverrunSetting;
use crate::bus::BusProfile;
use crate::can::transport::IdFilter;
use crate::rt::OverrunPolicy;

/// The IDs the plant reads: its profile's input messages, the ECU's own messages it supervises
/// (`[ecu]`), and FAULT_CTRL unless the profile uses its identifier.
pub fn command_filter(profile: &BusProfile) -> IdFilter {
    let ids: Vec<_> = profile
        .inputs()
        .iter()
        .map(|m| m.id())
        .chain(ecu_ids(profile))
        .chain(fault_ctrl(profile))
        .collect();
    IdFilter::only(&ids)
}

fn ecu_ids(profile: &BusProfile) -> impl Iterator<Item = crate::can::CanId> + '_ {
    profile.ecu().messages.iter().map(|w| w.map.id())
}

fn fault_ctrl(profile: &BusProfile) -> Option<crate::can::CanId> {
    super::fault_ctrl::fault_ctrl_free(profile).then(super::fault_ctrl::fault_ctrl_id)
}

/// The plant's filter: its input IDs (the commands it reads, the ECU's own messages it
/// supervises) and its output IDs (a frame on one
/// of those that the plant did not send is a bus conflict; the transports never return the
/// plant's own frames).
pub fn plant_filter(profile: &BusProfile) -> IdFilter {
    let ids: Vec<_> = profile
        .inputs()
        .iter()
        .chain(profile.outputs())
        .map(|m| m.id())
        .chain(ecu_ids(profile))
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
