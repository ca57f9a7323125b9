//! An ECU session on a bus: the ECU's loop playing its plan against a plant in real time, and
//! what came back: the run's summary (as `simulate` prints it, from the decoded frames), the
//! round-trip latency and the ECU loop's timing.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use super::ecu_on_bus::{EcuOnBus, EcuPlan};
use super::ecu_report::{EcuReport, SessionCase};
use super::phase::SessionPhase;
use super::records::EcuLog;
use crate::bus::BusProfile;
use crate::can::transport::Transport;
use crate::rt::LoopTiming;
use crate::rt::{self, CpuPin, LoopConfig, RtOptions};
use crate::sim::{Figure, Summary};
use std::time::Duration;

/// The built-in PID's fail-safe: zero torque when no ROLL_STATE arrived for this long, s
/// (20 ROLL_STATE periods).
pub const ROLL_TIMEOUT_S: f64 = 0.02;

/// Frames the ECU's logging channel holds: about 4 s of both directions at the DBC's rates.
const LOG_CAPACITY: usize = 32_768;

/// An open bus for an ECU session, with its names.
pub struct SessionBus {
    /// The transport.
    pub transport: Box<dyn Transport>,
    /// The bus as the report names it, e.g. `socketcan vcan0`.
    pub name: String,
    /// The bus profile both sides speak.
    pub profile: Arc<BusProfile>,
}

/// Runs one ECU session on an open bus, handing every frame it sent and received to `record` (on
/// a logging thread) if given, its loop's releases placed by `phase`. `on_setup` gets the
/// loop's real-time set-up report before the first tick.
#[allow(clippy::too_many_arguments)]
pub fn run_session(
    plan: EcuPlan,
    case: SessionCase,
    bus: SessionBus,
    record: Option<Box<dyn FnMut(EcuLog) + Send>>,
    rt: RtOptions,
    phase: SessionPhase,
    stop: Arc<AtomicBool>,
    on_setup: impl FnOnce(&str),
) -> anyhow::Result<EcuReport> {
    let handler = EcuOnBus::new(plan, bus.profile, bus.transport)?;
    let period_ns = (handler.tick_s() * 1e9).round() as u64;
    let recording = record.is_some();
    let (sink, log_thread) = match record {
        Some(mut consume) => {
            let (sink, thread) =
                rt::spawn_logger(LOG_CAPACITY, Duration::from_millis(2), move |rec| {
                    consume(rec)
                })?;
            (sink, Some(thread))
        }
        None => (rt::LogSink::none(), None),
    };
    // The ECU sends along its rule by wall clock: after a stall it skips to where the rule is
    // now rather than bursting the missed commands at the plant (see `EcuOnBus`).
    let config = LoopConfig {
        period_ns,
        overrun: rt::OverrunPolicy::Skip,
        phase_anchor_ns: phase.anchor_ns,
        ..LoopConfig::default()
    };
    let (setup, join) = rt::spawn_loop(rt, rt::MonotonicClock::new(), config, handler, sink, stop)?;
    on_setup(&format!("{setup}bus: {}", bus.name));
    let outcome = join
        .join()
        .map_err(|_| anyhow::anyhow!("the ECU loop thread panicked"))??;
    if let Some(t) = log_thread {
        t.join()?;
    }
    let ecu = outcome.handler;
    if let Some(e) = ecu.error() {
        return Err(e.into());
    }
    let counters = ecu.counters();
    let latency = ecu.latency();
    let (latency_us, latency_counts) = (latency.percentiles(), latency.counts());
    let expected_samples = ecu.expected_samples();
    let complete = ecu.is_complete();
    let plant_lost_at_s = ecu.plant_lost_at_s();
    let lost_roll_frames = ecu.lost_roll_frames();
    let ambiguous_samples = ecu.ambiguous_samples();
    let not_on_bus = not_on_bus(ecu.profile());
    let steer_echo = ecu.measures_round_trips();
    // Without the echo the ECU cannot tell which command a sample reflects: no lag is measured.
    let steer_lag_ticks = ecu.steer_lag_ticks().filter(|_| steer_echo);
    let frames_sent = names(ecu.profile().inputs(), &counters.sent);
    let frames_received = names(ecu.profile().outputs(), &counters.received);
    let send_gaps = ecu
        .profile()
        .inputs()
        .iter()
        .map(|m| m.name().to_owned())
        .zip(ecu.send_gaps())
        .collect();
    let run = ecu.into_samples();
    Ok(EcuReport {
        case,
        bus: bus.name,
        summary: (!run.is_empty()).then(|| Summary::of(&run)),
        not_on_bus,
        steer_echo,
        samples: run.len(),
        expected_samples,
        complete,
        plant_lost_at_s,
        lost_roll_frames,
        steer_lag_ticks,
        ambiguous_samples,
        latency_us,
        latency_counts,
        frames_sent,
        send_gaps,
        frames_received,
        bad_frames: counters.bad_frames,
        bus_errors: counters.send_errors + counters.recv_errors,
        error_frames: counters.error_frames,
        plant_faults: match counters.plant_faults {
            f if f == crate::bus::FaultBits::NONE => "none".to_owned(),
            f => format!("{f:?}"),
        },
        plant_overruns: counters.plant_overruns,
        ecu_loop: LoopTiming::of(&outcome.stats),
        phase,
        // Without a record the sink has no consumer and counts every record as dropped.
        log_dropped: if recording { outcome.log_dropped } else { 0 },
        run,
    })
}

/// The summary's figures whose quantities `profile` does not carry.
fn not_on_bus(profile: &BusProfile) -> Vec<Figure> {
    use crate::bus::quantity::Output as O;
    let missing = |qs: &[O]| qs.iter().any(|q| profile.output_message(*q).is_none());
    [
        (Figure::LateralAccel, &[O::LateralAccel][..]),
        (Figure::WheelLoads, &O::WHEEL_LOADS[..]),
        (
            Figure::LoadTransfer,
            &[O::LoadTransferFront, O::LoadTransferRear][..],
        ),
        (Figure::Position, &[O::PositionX, O::PositionY][..]),
        (Figure::Speed, &[O::Speed][..]),
    ]
    .into_iter()
    .filter(|(_, qs)| missing(qs))
    .map(|(figure, _)| figure)
    .collect()
}

fn names(maps: &[crate::bus::MessageMap], counts: &[u64]) -> Vec<(String, u64)> {
    maps.iter()
        .zip(counts)
        .map(|(m, n)| (m.name().to_owned(), *n))
        .collect()
}

/// The ECU loop's real-time set-up beside a plant set up with `plant`: on `cpu` (default another
/// CPU than the plant's), at `priority` (default one below the plant's SCHED_FIFO priority).
pub fn ecu_rt_options(plant: RtOptions, cpu: Option<usize>, priority: Option<i32>) -> RtOptions {
    let mut o = plant;
    o.cpu = match (cpu, plant.cpu.resolve()) {
        (Some(cpu), _) => CpuPin::Cpu(cpu),
        (None, None) => CpuPin::None,
        (None, Some(0)) => CpuPin::Last,
        (None, Some(_)) => CpuPin::Cpu(0),
    };
    o.fifo_priority = o.fifo_priority.map(|p| priority.unwrap_or((p - 1).max(1)));
    o
}
