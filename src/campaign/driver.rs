//! What a real-time case's two ways (the plant in-process, [`super::realtime`]; in another
//! process, [`super::external`]) share: the bus and set-up, rollplant's driver playing the case,
//! and what the frames of a run tell: when it started, its ABAR_CMD times and the plant's faults.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use super::lockstep::{CampaignBus, driver_plan};
use super::suite::Case;
use crate::bus::FaultBits;
use crate::bus::quantity::Input;
use crate::can::Frame;
use crate::can::transport::Endpoint;
use crate::ecu::{
    Controller, EcuOnBus, SessionBus, SessionCase, SessionPhase, ecu_rt_options, run_session,
};
use crate::plant::run_command;
use crate::rt::{MonotonicClock, RtOptions};

/// The bus and set-up of a real-time campaign.
#[derive(Debug, Clone)]
pub struct RealTime {
    /// The bus.
    pub transport: Endpoint,
    /// Real-time set-up of the plant loop (the driver's runs one priority below).
    pub rt: RtOptions,
    /// The plant loop's clock (with its spin margin).
    pub clock: MonotonicClock,
    /// The ECU under test is another process: the driver sends no ABAR_CMD.
    pub external_ecu: bool,
    /// The plant is another process (`rollplant run --allow-fault-injection` on the same bus):
    /// the case's faults go to it as FAULT_CTRL frames, and the metrics come from the bus.
    pub external_plant: bool,
}

/// Why the driver's run did not complete, if it did not.
pub(super) fn incomplete(report: &crate::ecu::EcuReport) -> Option<String> {
    (!report.complete).then(|| match report.plant_lost_at_s {
        Some(t) => format!("plant lost at {t:.3} s"),
        None => "the run did not reach its duration".to_owned(),
    })
}

/// The times of the ABAR_CMD frames among `frames` from `start_ns` on, s after it.
pub(super) fn abar_times_s<'a>(
    frames: impl Iterator<Item = (u64, &'a Frame)>,
    profile: &crate::bus::BusProfile,
    start_ns: u64,
) -> Vec<f64> {
    let abar_id = profile
        .input_message(Input::BarTorqueFront)
        .map(|k| profile.inputs()[k].id());
    frames
        .filter(|(t, f)| Some(f.can_id()) == abar_id && *t >= start_ns)
        .map(|(t, _)| (t - start_ns) as f64 * 1e-9)
        .collect()
}

/// Plays rollplant's driver for `case` (and the built-in ECU unless another process is the ECU)
/// until the run's end.
pub(super) fn drive(
    case: &Case,
    bus: &CampaignBus,
    setup: &RealTime,
    phase: SessionPhase,
) -> anyhow::Result<crate::ecu::EcuReport> {
    let plan = driver_plan(case, (!setup.external_ecu).then_some(bus.ecu), 2.0)?;
    let ecu_case = SessionCase {
        maneuver: case.rule.name.clone(),
        speed_kmh: case.speed_kmh,
        bar: case.bar,
        controller: if plan.pid.is_some() {
            Controller::Pid
        } else {
            Controller::None
        },
        duration_s: case.duration_s,
    };
    let profile = Arc::clone(&bus.profile);
    setup
        .transport
        .open(&EcuOnBus::filter(&profile))
        .map_err(anyhow::Error::from)
        .and_then(|transport| {
            let session = SessionBus {
                transport,
                name: setup.transport.interface.to_string(),
                profile: Arc::clone(&profile),
            };
            run_session(
                plan,
                ecu_case,
                session,
                None,
                ecu_rt_options(setup.rt, None, None),
                phase,
                Arc::new(AtomicBool::new(false)),
                |_| {},
            )
        })
}

/// The faults the plant reported in its status frames from `start_ns` on (the start-up before
/// the driver's reset, when commands had not begun, is not part of the run). `frames`: every
/// frame seen, with its time.
pub(super) fn faults_in_run<'a>(
    frames: impl Iterator<Item = (u64, &'a Frame)>,
    profile: &crate::bus::BusProfile,
    start_ns: u64,
) -> FaultBits {
    frames
        .filter(|(t, _)| *t > start_ns)
        .filter_map(|(_, f)| profile.decode_output(f))
        .fold(FaultBits::NONE, |f, (_, v)| {
            f | crate::plant::faults_from_values(&v)
        })
}

/// When the first status frame after `start_ns` among `frames` carried Rollover, s after it.
pub(super) fn rolled_over_in_run<'a>(
    frames: impl Iterator<Item = (u64, &'a Frame)>,
    profile: &crate::bus::BusProfile,
    start_ns: u64,
) -> Option<f64> {
    frames
        .filter(|(t, _)| *t > start_ns)
        .filter_map(|(t, f)| Some((t, profile.decode_output(f)?.1)))
        .find(|(_, v)| crate::plant::faults_from_values(v).contains(FaultBits::ROLLOVER))
        .map(|(t, _)| (t - start_ns) as f64 * 1e-9)
}

/// When the run started, on the frames' clock: the first Run command after the driver's last
/// Reset (0 if there is none). On a bus with no run command (a vehicle's database: the plant
/// runs from its start settings, its first tick publishing its outputs) the first frame of one
/// of the plant's outputs.
pub(super) fn run_start_ns<'a>(
    frames: impl Iterator<Item = (u64, &'a Frame)> + Clone,
    profile: &crate::bus::BusProfile,
) -> u64 {
    if profile.input_message(Input::RunCommand).is_none() {
        return frames
            .filter(|(_, f)| profile.outputs().iter().any(|m| m.id() == f.can_id()))
            .map(|(t, _)| t)
            .next()
            .unwrap_or(0);
    }
    let mut start = 0;
    let mut reset = false;
    for (t, f) in frames {
        let Some((_, v)) = profile.decode_input(f) else {
            continue;
        };
        match v.get(Input::RunCommand) {
            c if c == run_command::RESET => reset = true,
            c if c == run_command::RUN && reset => {
                start = t;
                reset = false;
            }
            _ => {}
        }
    }
    start
}
