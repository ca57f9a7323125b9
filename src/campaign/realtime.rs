//! Running one case in real time, as on a bench: the plant (`rollplant run`, with the case's
//! faults) and rollplant's driver (PLANT_CTRL and the steering along the rule) each in their own
//! real-time loop, phase-locked as in `rollplant bench`, on a real bus. The ECU under test is
//! another process on that bus (`--ecu-cmd`) or one rollplant plays in the driver's loop.
//!
//! The metrics come from the plant's own record: its CSV (the state of every tick) and its
//! candump log (every frame it read and sent), read back after the run. A plant in another
//! process is [`super::external`]'s.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context;

use super::metrics::RunRecord;
use super::run::{BenchTiming, CampaignBus, CaseRun, driver_plan, push_sample};
use super::suite::Case;
use crate::bench::{
    Case as EcuCase, Controller, EcuOnBus, SessionBus, SessionPhase, ecu_rt_options, run_session,
    start_plant,
};
use crate::bus::FaultBits;
use crate::bus::profile::BusArgs;
use crate::bus::quantity::Input;
use crate::bus::supervision::RejectKind;
use crate::can::Frame;
use crate::can::candump::read_log;
use crate::can::transport::TransportArgs;
use crate::plant::inject::Injector;
use crate::plant::{RunArgs, run_command};
use crate::rt::{Clock, MonotonicClock, RtArgs};

/// The bus and set-up of a real-time campaign.
#[derive(Debug, Clone)]
pub struct RealTime {
    /// The bus.
    pub transport: TransportArgs,
    /// The bus profile as given (the plant loads it again).
    pub bus_args: BusArgs,
    /// Real-time set-up of the plant loop (the driver's runs one priority below).
    pub rt: RtArgs,
    /// The ECU under test is another process: the driver sends no ABAR_CMD.
    pub external_ecu: bool,
    /// The plant is another process (`rollplant run --allow-fault-injection` on the same bus):
    /// the case's faults go to it as FAULT_CTRL frames, and the metrics come from the bus.
    pub external_plant: bool,
    /// Recording and streaming of the in-process plant (an MCAP file per case).
    pub live: crate::live::LiveArgs,
}

/// Runs `case` in real time; the plant's CSV and candump log go to `work`.
pub fn run_case_realtime(
    case: &Case,
    bus: &CampaignBus,
    setup: &RealTime,
    work: &Path,
    stem: &str,
) -> anyhow::Result<CaseRun> {
    if setup.external_plant {
        return super::external::run_case_external(case, bus, setup);
    }
    let csv = work.join(format!("{stem}.plant.csv"));
    let candump = work.join(format!("{stem}.plant.log"));
    let clock = MonotonicClock::new();
    let anchor_ns = clock.now_ns();
    let dt = bus.dt;
    let period_ns = (dt * 1e9).round() as u64;
    let run_args = RunArgs {
        transport: setup.transport.clone(),
        bus: setup.bus_args.clone(),
        config: bus.config.clone(),
        vehicle: bus.vehicle.clone(),
        speed_kmh: Some(case.speed_kmh),
        bar: Some(case.bar),
        duration: None,
        csv: Some(csv.clone()),
        candump: Some(candump.clone()),
        json: false,
        allow_fault_injection: false,
        rt: setup.rt.clone(),
        live: crate::live::LiveArgs {
            mcap: setup.live.mcap.as_deref().map(|p| per_case(p, stem)),
            ..setup.live.clone()
        },
        phase_anchor_ns: Some(anchor_ns),
        inject: Some(Injector::new(
            case.faults.iter().map(|(_, s)| *s).collect(),
            case.seed,
        )),
    };
    let plant_stop = Arc::new(AtomicBool::new(false));
    let (_, plant) = start_plant(run_args, Arc::clone(&plant_stop))?;

    let profile = Arc::clone(&bus.profile);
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
    let report = driver?;

    let samples = read_samples(&csv)?;
    let log = std::fs::read_to_string(&candump)
        .with_context(|| format!("cannot read {}", candump.display()))?;
    let records = read_log(log.as_bytes())?;
    let logged = records.iter().map(|r| (r.timestamp_ns, &r.frame));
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
            round_trip_us: report.latency_us,
            rollover_roll_rad: rollover_roll_rad(bus)?,
            unmeasured: Vec::new(),
        },
        frames: records.iter().map(|r| (r.timestamp_ns, r.frame)).collect(),
        incomplete: incomplete(&report),
        timing: Some(BenchTiming {
            monotonic_s: [anchor_ns, clock.now_ns()].map(|t| t as f64 * 1e-9),
            driver: report.ecu_loop.clone(),
            plant: Some(summary.timing.clone()),
        }),
    })
}

/// The campaign vehicle's rollover roll angle, rad.
pub(super) fn rollover_roll_rad(bus: &CampaignBus) -> anyhow::Result<f64> {
    let vehicle = match &bus.vehicle {
        Some(p) => crate::config::load_vehicle_for_step(p, bus.dt)?,
        None => crate::model::VehicleParams::paper(),
    };
    Ok(vehicle.body.rollover_roll_rad)
}

/// Why the driver's run did not complete, if it did not.
pub(super) fn incomplete(report: &crate::bench::EcuReport) -> Option<String> {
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

/// `path` with `-stem` before its extension: `run.mcap` -> `run-fig5-75-active.mcap`.
fn per_case(path: &Path, stem: &str) -> std::path::PathBuf {
    let name = match (path.file_stem(), path.extension()) {
        (Some(s), Some(e)) => format!("{}-{stem}.{}", s.to_string_lossy(), e.to_string_lossy()),
        (Some(s), None) => format!("{}-{stem}", s.to_string_lossy()),
        _ => format!("{stem}.mcap"),
    };
    path.with_file_name(name)
}

/// Plays rollplant's driver for `case` (and the built-in ECU unless another process is the ECU)
/// until the run's end.
pub(super) fn drive(
    case: &Case,
    bus: &CampaignBus,
    setup: &RealTime,
    phase: SessionPhase,
) -> anyhow::Result<crate::bench::EcuReport> {
    let plan = driver_plan(case, (!setup.external_ecu).then_some(bus.ecu), 2.0)?;
    let ecu_case = EcuCase {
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
                interface: setup
                    .transport
                    .channel
                    .clone()
                    .unwrap_or_else(|| setup.transport.interface.to_string()),
                profile: Arc::clone(&profile),
            };
            run_session(
                plan,
                ecu_case,
                session,
                None,
                ecu_rt_options(&setup.rt, None, None),
                phase,
                Arc::new(AtomicBool::new(false)),
                |_| {},
            )
        })
}

/// The plant's CSV read back as samples: the run after the driver's last reset.
fn read_samples(path: &Path) -> anyhow::Result<Vec<crate::sim::Sample>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut samples = Vec::new();
    for (k, line) in text.lines().enumerate().skip(1) {
        let s = crate::report::parse_csv_row(line)
            .map_err(|e| anyhow::anyhow!("{}:{}: {e}", path.display(), k + 1))?;
        push_sample(&mut samples, s.time, s.out);
    }
    Ok(samples)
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

/// When the run started, on the frames' clock: the first Run command after the driver's last
/// Reset (0 if there is none).
pub(super) fn run_start_ns<'a>(
    frames: impl Iterator<Item = (u64, &'a Frame)>,
    profile: &crate::bus::BusProfile,
) -> u64 {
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
