//! Running one case in real time, as on a bench: the plant (with the case's faults) and
//! rollplant's driver (PLANT_CTRL and the steering along the rule) each in their own real-time
//! loop, phase-locked as in `rollplant bench`, on a real bus. The ECU under test is another
//! process on that bus (`--ecu-cmd`) or one rollplant plays in the driver's loop.
//!
//! The metrics come from the plant's own record, kept by its logging thread: the state of every
//! tick and every frame it read and sent. The command's own logs of the plant (files, viewers)
//! are handed in as [`PlantLogs`] and written beside it.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use super::PlantLogs;
use super::driver::{RealTime, abar_times_s, drive, faults_in_run, incomplete, run_start_ns};
use super::lockstep::{BenchTiming, CampaignBus, CaseRun, case_plant, push_sample};
use super::metrics::RunRecord;
use super::suite::Case;
use crate::bus::FaultBits;
use crate::bus::supervision::RejectKind;
use crate::can::Frame;
use crate::ecu::SessionPhase;
use crate::plant::{LogRecord, RealTimeSettings, Recorder, plant_filter, realtime};
use crate::rt::{Clock, MonotonicClock};
use crate::sim::Sample;

/// What the plant's logging thread keeps for the metrics: the run's samples (after the driver's
/// last reset) and every frame the plant read and sent, on CLOCK_REALTIME (as a candump log of
/// the plant has them).
#[derive(Default)]
struct Kept {
    samples: Vec<Sample>,
    frames: Vec<(u64, Frame)>,
    /// When the plant raised Rollover, model time s.
    rolled_over_at_s: Option<f64>,
}

/// Runs `case` in real time with the plant in this process, `logs` recording it too.
pub fn run_case_realtime(
    case: &Case,
    bus: &CampaignBus,
    setup: &RealTime,
    logs: &mut dyn PlantLogs,
) -> anyhow::Result<CaseRun> {
    let clock = MonotonicClock::new();
    let anchor_ns = clock.now_ns();
    let period_ns = (bus.dt() * 1e9).round() as u64;
    let profile = Arc::clone(&bus.profile);
    let plant = case_plant(case, bus)?;
    let plant_bus = setup.transport.open_reconnecting(&plant_filter(&profile))?;
    let interface = setup.transport.log_name();
    let Recorder {
        record: mut theirs,
        failed,
    } = logs.start(case, &plant, &interface)?;
    let kept = Arc::new(Mutex::new(Kept::default()));
    let realtime_offset_ns = crate::can::transport::ArrivalClock::new().offset_ns();
    let ours = Arc::clone(&kept);
    let recorder = Recorder {
        record: Box::new(move |r: LogRecord| {
            {
                let mut k = ours.lock().expect("record lock");
                match r {
                    LogRecord::Tick(t) => {
                        if push_sample(&mut k.samples, t.model_time_s, t.out) {
                            k.rolled_over_at_s = None;
                        }
                        if k.rolled_over_at_s.is_none() && t.faults.contains(FaultBits::ROLLOVER) {
                            k.rolled_over_at_s = Some(t.model_time_s);
                        }
                    }
                    LogRecord::FrameIn(ns, f) | LogRecord::FrameOut(ns, f) => k
                        .frames
                        .push(((i128::from(ns) + realtime_offset_ns).max(0) as u64, f)),
                    LogRecord::Conflict(..) | LogRecord::FaultCtrlRejected(..) => {}
                }
            }
            theirs(r)
        }),
        failed,
    };
    let settings = RealTimeSettings {
        rt: setup.rt,
        clock: setup.clock,
        releases: None,
        phase_anchor_ns: Some(anchor_ns),
        stop_at_pause: true,
    };
    let plant_stop = Arc::new(AtomicBool::new(false));
    let (_, plant) = realtime::spawn(
        plant,
        plant_bus,
        settings,
        recorder,
        Arc::clone(&plant_stop),
    )?;

    let driver = drive(
        case,
        bus,
        setup,
        SessionPhase::after_plant(anchor_ns, period_ns, 0.5),
    );
    plant_stop.store(true, Ordering::Release);
    let summary = plant
        .join()
        .map_err(|_| anyhow::anyhow!("the plant thread panicked"))??;
    logs.finish()?;
    let report = driver?;

    let Kept {
        samples,
        frames,
        rolled_over_at_s,
    } = std::mem::take(&mut *kept.lock().expect("record lock"));
    let logged = frames.iter().map(|(t, f)| (*t, f));
    let start_ns = run_start_ns(logged.clone(), &profile);
    let abar_times_s = abar_times_s(logged.clone(), &profile, start_ns);
    let faults = faults_in_run(logged, &profile, start_ns);
    let rejected = RejectKind::ALL
        .iter()
        .zip(&summary.rejected)
        .map(|(k, (_, n))| (k.name().to_owned(), *n))
        .collect();
    Ok(CaseRun {
        record: RunRecord {
            samples,
            abar_times_s,
            faults,
            rejected,
            ecu_timeouts: summary.ecu_messages.iter().map(|m| m.timeouts).sum(),
            ecu_rejected: RejectKind::ALL
                .iter()
                .zip(&summary.ecu_rejected)
                .map(|(k, (_, n))| (k.name().to_owned(), *n))
                .collect(),
            round_trip_us: report.latency_us,
            rollover_roll_rad: bus.vehicle.body.rollover_roll_rad,
            seats: bus.vehicle.seats.clone(),
            rolled_over_at_s,
            timeouts: summary.timeouts.clone(),
            unmeasured: Vec::new(),
        },
        frames,
        incomplete: incomplete(&report),
        timing: Some(BenchTiming {
            monotonic_s: [anchor_ns, clock.now_ns()].map(|t| t as f64 * 1e-9),
            driver: report.ecu_loop.clone(),
            driver_send_gaps: report.send_gaps.clone(),
            plant: Some(summary.timing.clone()),
        }),
        bus: interface,
    })
}
