//! Running one case in real time, as on a bench: the plant (`rollplant run`, with the case's
//! faults) and rollplant's driver (PLANT_CTRL and the steering along the rule) each in their own
//! real-time loop, phase-locked as in `rollplant bench`, on a real bus. The ECU under test is
//! another process on that bus (`--ecu-cmd`) or one rollplant plays in the driver's loop.
//!
//! The metrics come from the plant's own record: its CSV (the state of every tick) and its
//! candump log (every frame it read and sent), read back after the run.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context;

use super::metrics::RunRecord;
use super::run::{CampaignBus, CaseRun, driver_plan, push_sample};
use super::suite::Case;
use crate::bench::{
    Case as EcuCase, Controller, EcuOnBus, SessionBus, SessionPhase, ecu_rt_options, run_session,
    start_plant,
};
use crate::bus::FaultBits;
use crate::bus::profile::BusArgs;
use crate::bus::quantity::Input;
use crate::bus::quantity::{Output, OutputValues};
use crate::bus::supervision::RejectKind;
use crate::can::Frame;
use crate::can::candump::{Direction, read_log};
use crate::can::transport::TransportArgs;
use crate::can::transport::{Event, IdFilter};
use crate::plant::fault_ctrl::FaultCtrl;
use crate::plant::inject::Injector;
use crate::plant::inject::REMOTE_SLOTS;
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
        return run_case_external(case, bus, setup);
    }
    let csv = work.join(format!("{stem}.plant.csv"));
    let candump = work.join(format!("{stem}.plant.log"));
    let anchor_ns = MonotonicClock::new().now_ns();
    let dt = crate::config::load_plant(bus.config.as_deref())?.dt;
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
    let abar_id = profile
        .input_message(Input::BarTorqueFront)
        .map(|k| profile.inputs()[k].id());
    let abar_times_s = records
        .iter()
        .filter(|r| r.direction == Some(Direction::Received) && Some(r.frame.can_id()) == abar_id)
        .filter(|r| r.timestamp_ns >= start_ns)
        .map(|r| (r.timestamp_ns - start_ns) as f64 * 1e-9)
        .collect();
    let faults = faults_in_run(logged, &profile, start_ns);
    let rejected = RejectKind::ALL
        .iter()
        .zip(&summary.rejected)
        .map(|(k, (_, n))| (k.name().to_owned(), *n))
        .collect();
    let vehicle = match &bus.vehicle {
        Some(p) => crate::config::load_vehicle_for_step(p, dt)?,
        None => crate::model::VehicleParams::paper(),
    };
    Ok(CaseRun {
        record: RunRecord {
            samples,
            abar_times_s,
            faults,
            rejected,
            round_trip_us: report.latency_us,
            rollover_roll_rad: vehicle.body.rollover_roll_rad,
            unmeasured: Vec::new(),
        },
        frames: records.iter().map(|r| (r.timestamp_ns, r.frame)).collect(),
        incomplete: (!report.complete).then(|| match report.plant_lost_at_s {
            Some(t) => format!("plant lost at {t:.3} s"),
            None => "the run did not reach its duration".to_owned(),
        }),
    })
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
fn drive(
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

/// Runs `case` against a plant another process runs: sends the case's faults as FAULT_CTRL
/// (every slot cleared first), drives the run, and measures it from what a monitor on the bus
/// saw (the plant's outputs, sample and hold at each RollAngle frame, on the monitor's arrival
/// times from the driver's Run command on).
fn run_case_external(case: &Case, bus: &CampaignBus, setup: &RealTime) -> anyhow::Result<CaseRun> {
    let dt = crate::config::load_plant(bus.config.as_deref())?.dt;
    let period_ns = (dt * 1e9).round() as u64;
    let profile = Arc::clone(&bus.profile);
    if case.faults.len() > REMOTE_SLOTS {
        anyhow::bail!(
            "{} faults: a plant in another process takes at most {REMOTE_SLOTS}",
            case.faults.len()
        );
    }
    let mut frames = Vec::new();
    for slot in 0..REMOTE_SLOTS {
        frames.push(FaultCtrl::Clear { slot });
    }
    for (slot, (_, s)) in case.faults.iter().enumerate() {
        frames.extend(FaultCtrl::for_scheduled(slot, s, &profile, dt)?);
    }
    let mut sender = setup.transport.open(&IdFilter::only(&[]))?;
    for f in &frames {
        sender
            .send(&f.encode())
            .map_err(|e| anyhow::anyhow!("cannot send FAULT_CTRL: {e}"))?;
    }

    let monitor_stop = Arc::new(AtomicBool::new(false));
    let mut monitor_bus = setup.transport.open(&IdFilter::all())?;
    let stop = Arc::clone(&monitor_stop);
    let monitor = std::thread::spawn(move || {
        let mut seen = Vec::with_capacity(1 << 16);
        while !stop.load(Ordering::Acquire) {
            match monitor_bus.recv() {
                Ok(Some(r)) => {
                    if let Event::Frame(f) = r.event {
                        seen.push((r.arrival_ns, f));
                    }
                }
                Ok(None) => std::thread::sleep(std::time::Duration::from_micros(100)),
                Err(_) => std::thread::sleep(std::time::Duration::from_millis(1)),
            }
        }
        seen
    });
    let anchor_ns = MonotonicClock::new().now_ns();
    let report = drive(
        case,
        bus,
        setup,
        SessionPhase::after_plant(anchor_ns, period_ns, 0.5),
    );
    monitor_stop.store(true, Ordering::Release);
    let seen = monitor
        .join()
        .map_err(|_| anyhow::anyhow!("the bus monitor panicked"))?;
    let report = report?;

    let inputs = seen.iter().map(|(t, f)| (*t, f));
    let start_ns = run_start_ns(inputs.clone(), &profile);
    let abar_id = profile
        .input_message(Input::BarTorqueFront)
        .map(|k| profile.inputs()[k].id());
    let after = |t: u64| t >= start_ns;
    let abar_times_s = seen
        .iter()
        .filter(|(t, f)| Some(f.can_id()) == abar_id && after(*t))
        .map(|(t, _)| (t - start_ns) as f64 * 1e-9)
        .collect();
    // One sample per plant step that put a frame on the bus (on the step grid: the arrival's
    // jitter is below half a period), holding each quantity's last value; the bus carries no
    // sample for a step it carried no frame of (BusOff).
    let mut samples = Vec::new();
    let mut held = OutputValues::default();
    let mut step_of_held = None;
    // Where the plant does not publish the delivered bar torque, the commanded one stands in.
    let torque_from_cmd = profile.output_message(Output::BarTorqueFront).is_none();
    for (t, f) in seen.iter().filter(|(t, _)| after(*t)) {
        if torque_from_cmd && let Some((_, v)) = profile.decode_input(f) {
            for (i, o) in [
                (Input::BarTorqueFront, Output::BarTorqueFront),
                (Input::BarTorqueRear, Output::BarTorqueRear),
            ] {
                if v.get(i).is_finite() {
                    held.set(o, v.get(i));
                }
            }
        }
        let Some((_, v)) = profile.decode_output(f) else {
            continue;
        };
        let step = ((t - start_ns) as f64 / period_ns as f64).round();
        if let Some(previous) = step_of_held.filter(|p| *p != step) {
            push_sample(&mut samples, previous * dt, outputs_of(&held));
        }
        step_of_held = Some(step);
        for q in Output::ALL {
            if v.get(*q).is_finite() {
                held.set(*q, v.get(*q));
            }
        }
    }
    if let Some(last) = step_of_held {
        push_sample(&mut samples, last * dt, outputs_of(&held));
    }
    let faults = faults_in_run(inputs, &profile, start_ns);
    let vehicle = match &bus.vehicle {
        Some(p) => crate::config::load_vehicle_for_step(p, dt)?,
        None => crate::model::VehicleParams::paper(),
    };
    // The bus has no rejection counts, but every rejection raises its kind's bit in the next
    // status window: a kind whose bit never came up had none; one that did, an unknown number.
    let mut unmeasured = unmeasured_from_bus(&profile);
    let mut rejected = Vec::new();
    for k in RejectKind::ALL {
        if faults.contains(k.fault()) {
            unmeasured.push(format!("rejected_{}", snake(k.name())));
            unmeasured.push("rejected_frames".to_owned());
        } else {
            rejected.push((k.name().to_owned(), 0));
        }
    }
    let incomplete = if !report.complete {
        Some(match report.plant_lost_at_s {
            Some(t) => format!("plant lost at {t:.3} s"),
            None => "the run did not reach its duration".to_owned(),
        })
    } else if !case.faults.is_empty() && !faults.contains(FaultBits::INJECTED_FAULT) {
        Some(
            "the plant never showed InjectedFault: start it with --allow-fault-injection"
                .to_owned(),
        )
    } else {
        None
    };
    Ok(CaseRun {
        record: RunRecord {
            samples,
            abar_times_s,
            faults,
            rejected,
            round_trip_us: report.latency_us,
            rollover_roll_rad: vehicle.body.rollover_roll_rad,
            unmeasured,
        },
        frames: seen,
        incomplete,
    })
}

/// The metrics a run measured from the bus cannot give: those of quantities the profile does
/// not carry. (The bar torque, when the plant does not publish it, is ABAR_CMD's command.)
fn unmeasured_from_bus(profile: &crate::bus::BusProfile) -> Vec<String> {
    let missing = |qs: &[Output]| qs.iter().any(|q| profile.output_message(*q).is_none());
    use Output::*;
    let needs: [(&[&str], &[Output]); 7] = [
        (
            &["max_roll_deg", "max_roll_diff_deg", "rolled_over"],
            &[RollAngle],
        ),
        (&["max_roll_rate_dps"], &[RollRate]),
        (
            &["min_wheel_load_n", "min_wheel_load_wheel", "lift_off_s"],
            &[WheelLoadFl, WheelLoadFr, WheelLoadRl, WheelLoadRr],
        ),
        (&["max_ltr_front"], &[LoadTransferFront]),
        (&["max_ltr_rear"], &[LoadTransferRear]),
        (&["max_lateral_accel_mps2"], &[LateralAccel]),
        (&["final_x_m", "final_y_m"], &[PositionX, PositionY]),
    ];
    needs
        .iter()
        .filter(|(_, qs)| missing(qs))
        .flat_map(|(ms, _)| ms.iter().map(|m| (*m).to_owned()))
        .collect()
}

/// `BadChecksum` as a metric's name has it: `bad_checksum`.
fn snake(name: &str) -> String {
    let mut out = String::new();
    for (i, c) in name.chars().enumerate() {
        if c.is_uppercase() && i > 0 {
            out.push('_');
        }
        out.push(c.to_ascii_lowercase());
    }
    out
}

/// The plant's outputs as the bus carries them (bus units) back in SI: the quantities the
/// campaign's metrics read.
fn outputs_of(v: &OutputValues) -> crate::model::Outputs {
    let rad = |q| v.get(q).to_radians();
    crate::model::Outputs {
        roll: rad(Output::RollAngle),
        roll_rate: rad(Output::RollRate),
        lateral_accel: v.get(Output::LateralAccel),
        wheel_load: [
            Output::WheelLoadFl,
            Output::WheelLoadFr,
            Output::WheelLoadRl,
            Output::WheelLoadRr,
        ]
        .map(|q| v.get(q)),
        load_transfer_ratio: [Output::LoadTransferFront, Output::LoadTransferRear]
            .map(|q| v.get(q)),
        x: v.get(Output::PositionX),
        y: v.get(Output::PositionY),
        bar_torque: [Output::BarTorqueFront, Output::BarTorqueRear].map(|q| v.get(q)),
        road_wheel_angle: rad(Output::RoadWheelAngle),
        speed: v.get(Output::Speed) / 3.6,
        ..Default::default()
    }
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
fn faults_in_run<'a>(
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
fn run_start_ns<'a>(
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
