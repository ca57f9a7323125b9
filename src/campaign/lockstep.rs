//! Running one case: the plant with the case's faults, rollplant's driver (PLANT_CTRL and the
//! steering along the rule) and the ECU under test, in lockstep over the in-process virtual bus
//! (one thread, ticks back to back on a manual clock: deterministic, as fast as the model
//! allows). A bus monitor records every frame for the candump log when the campaign keeps the
//! runs (`--report`); without it no endpoint listens beside the plant and the ECU.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use super::metrics::RunRecord;
use super::suite::Case;
use crate::bus::BusProfile;
use crate::bus::supervision::RejectKind;
use crate::can::Frame;
use crate::can::transport::{Event, IdFilter, Transport, VirtualBus};
use crate::ecu::{EcuOnBus, EcuPlan};
use crate::model::{Vehicle, VehicleParams};
use crate::plant::inject::Injector;
use crate::plant::{Plant, PlantOnBus, PlantSettings, command_filter};
use crate::rt::{
    Flow, LogSink, LoopConfig, LoopTiming, Stalls, TickHandler, TickInfo, lockstep_runner,
};
use crate::sim::Sample;
use serde::{Deserialize, Serialize};

/// The ECU under test, when rollplant plays it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum BuiltinEcu {
    /// The active-bar PID of `hil-config/ecu.toml`, with its fail-safe: zero torque when
    /// ROLL_STATE has been silent for 20 ms.
    BuiltinPid,
    /// The same PID without the fail-safe: it keeps controlling on the last roll it read (a weak
    /// ECU, to show that a suite catches it).
    WeakPid,
    /// An ECU that sends nothing (no ABAR_CMD at all).
    Silent,
}

/// Settings shared by every case of a campaign.
#[derive(Debug, Clone)]
pub struct CampaignBus {
    /// The bus profile.
    pub profile: Arc<BusProfile>,
    /// The plant's settings (each case sets its speed and bar), read once for the campaign.
    pub settings: PlantSettings,
    /// The vehicle, read and checked at the settings' step once for the campaign.
    pub vehicle: VehicleParams,
    /// The ECU under test.
    pub ecu: BuiltinEcu,
    /// The vehicle model of `vehicle`, built once: a case that varies no vehicle parameter
    /// clones it instead of building the model's tables again (a few million instructions a
    /// case, 6 % of the instructions of the shipped suite's lockstep run).
    nominal: Vehicle,
}

impl CampaignBus {
    /// The campaign's settings: `vehicle` is read and checked already.
    pub fn new(
        profile: Arc<BusProfile>,
        settings: PlantSettings,
        vehicle: VehicleParams,
        ecu: BuiltinEcu,
    ) -> Self {
        Self {
            nominal: Vehicle::new(vehicle.clone()),
            profile,
            settings,
            vehicle,
            ecu,
        }
    }

    /// The plant's step, s.
    pub fn dt(&self) -> f64 {
        self.settings.dt
    }
}

/// What a case's run left: the record to measure, the frames seen on the bus (model time in ns
/// and frame), and the ECU's error if it gave up.
#[derive(Debug, Clone)]
pub struct CaseRun {
    /// The record the metrics measure.
    pub record: RunRecord,
    /// Every frame on the bus, with the plant's loop time in ns.
    pub frames: Vec<(u64, Frame)>,
    /// Why the run did not complete, if it did not.
    pub incomplete: Option<String>,
    /// The timing of the loops rollplant ran for the case (real time only).
    pub timing: Option<BenchTiming>,
    /// The bus the case ran on, as a candump log's interface token names it (the virtual bus's
    /// name, the udp_multicast group, the SocketCAN interface).
    pub bus: String,
}

/// The timing of the loops rollplant ran for a real-time case, stalls included: what the bench's
/// own stalls (not the ECU's) did to a run is told apart by them. A stall of the driver's loop
/// longer than 14 ms may cost STEER_CMD a CounterJump (15 periods of a 4-bit counter), one longer
/// than 50 ms a CommandTimeout; one of the plant's beyond its catch-up bound re-anchors it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BenchTiming {
    /// CLOCK_MONOTONIC at the case's start and end, s: to line up other processes' logs (an ECU
    /// process's own stalls) with the case.
    pub monotonic_s: [f64; 2],
    /// The driver's loop: PLANT_CTRL, the steering, and the built-in ECU when rollplant plays it.
    pub driver: LoopTiming,
    /// Per message the driver sends, the gaps between its consecutive sends of more than two
    /// periods (ends on CLOCK_REALTIME, s): a wake-up gap of the loop plus a send late within
    /// its tick, which is what the plant sees.
    pub driver_send_gaps: Vec<(String, Stalls)>,
    /// The in-process plant's loop (none when the plant is another process).
    pub plant: Option<LoopTiming>,
}

impl BenchTiming {
    /// One line for a report: the loops' stalls.
    pub fn line(&self) -> String {
        let loop_line = |name: &str, t: &LoopTiming| {
            format!(
                "{name} loop {} stalls over 2 periods (longest {:.1} ms), {} re-anchorings",
                t.stalls.count,
                t.stalls.longest_ms(),
                t.reanchors
            )
        };
        let mut line = format!("bench: {}", loop_line("driver", &self.driver));
        if let Some(p) = &self.plant {
            line += &format!("; {}", loop_line("plant", p));
        }
        line
    }
}

/// What rollplant's driver plays for `case`: the steering rule and PLANT_CTRL, and the ECU under
/// test in the same loop when rollplant plays it (`ecu`; `None`: another node sends ABAR_CMD).
pub fn driver_plan(
    case: &Case,
    ecu: Option<BuiltinEcu>,
    connect_timeout_s: f64,
) -> anyhow::Result<EcuPlan> {
    let controls = matches!(ecu, Some(BuiltinEcu::BuiltinPid | BuiltinEcu::WeakPid));
    Ok(EcuPlan {
        rule: case.rule.clone(),
        speed: case.speed_kmh / 3.6,
        bar: case.bar,
        pid: if controls {
            Some(crate::config::load_ecu(None)?)
        } else {
            None
        },
        duration_s: case.duration_s,
        connect_timeout_s,
        send_abar: controls,
        roll_timeout_s: match ecu {
            Some(BuiltinEcu::WeakPid) => None,
            _ => Some(crate::ecu::ROLL_TIMEOUT_S),
        },
    })
}

/// Adds the outputs at model time `time` to a run's samples: a time before the last one is a
/// reset (the driver resets the plant before the run), which starts the run afresh and returns
/// true.
pub fn push_sample(samples: &mut Vec<Sample>, time: f64, out: crate::model::Outputs) -> bool {
    let reset = samples.last().is_some_and(|last| time < last.time);
    if reset {
        samples.clear();
    }
    if samples.last().is_none_or(|last| time > last.time) {
        samples.push(Sample { time, out });
    }
    reset
}

/// Most ticks a case may take beyond its duration (the driver's listening and reset phases).
const SETUP_TICKS: u64 = 5_000;

/// The plant of `case` on `bus`'s settings: its speed and bar, its scheduled faults injected.
pub(super) fn case_plant(case: &Case, bus: &CampaignBus) -> anyhow::Result<Plant> {
    let settings = PlantSettings {
        // The suite checked the case's speed against SPEED_KMH.
        speed: case.speed_kmh / 3.6,
        bar_mode: case.bar,
        ..bus.settings
    };
    let mut vehicle = if case.vehicle.is_empty() {
        bus.nominal.clone()
    } else {
        let mut params = bus.vehicle.clone();
        for (p, x) in &case.vehicle {
            (p.set)(&mut params, *x);
        }
        // Each value is in its range (the suite checked it); the combination is checked here.
        crate::config::validate_vehicle(&format!("the vehicle of case {}", case.name), &params)?;
        Vehicle::new(params)
    };
    if let Some(road) = &case.road {
        vehicle = vehicle.with_road(Arc::clone(&road.table));
    }
    let mut plant = Plant::new(vehicle, Arc::clone(&bus.profile), settings);
    plant.inject(Injector::new(
        case.faults.iter().map(|(_, s)| *s).collect(),
        case.seed,
    ));
    Ok(plant)
}

/// Runs `case` in lockstep; with `record_frames`, every frame on the bus is in the run (for the
/// candump log of a report), else the run's frames are empty.
pub fn run_case(
    case: &Case,
    bus: &CampaignBus,
    channel: &str,
    record_frames: bool,
) -> anyhow::Result<CaseRun> {
    let profile = Arc::clone(&bus.profile);
    let plant = case_plant(case, bus)?;
    let dt = plant.settings().dt;
    let rollover_roll_rad = plant.vehicle().params().body.rollover_roll_rad;
    let seats = plant.vehicle().params().seats.clone();
    // On the manual clock the plant times frames at the step that reads them and the ECU at its
    // read: the bus carries no wall-clock times.
    let plant_bus = VirtualBus::open(Some(channel), &command_filter(&profile)).untimed();
    let mut plant = PlantOnBus::timed_at_read(plant, Box::new(plant_bus));
    let mut monitor = record_frames.then(|| VirtualBus::open(Some(channel), &IdFilter::all()));

    let plan = driver_plan(case, Some(bus.ecu), 1.0)?;
    let ecu_bus = VirtualBus::open(Some(channel), &EcuOnBus::filter(&profile)).untimed();
    let mut ecu = EcuOnBus::new(plan, Arc::clone(&profile), Box::new(ecu_bus))?;
    let every = ((ecu.tick_s() / dt).round() as u64).max(1);
    // ABAR_CMD's times: the ticks the ECU sent it in (the plant reads it in the same tick).
    let abar = profile.input_message(crate::bus::quantity::Input::BarTorqueFront);

    let releases = (case.duration_s / dt).ceil() as u64 + SETUP_TICKS;
    let mut runner = lockstep_runner(&LoopConfig {
        releases: Some(releases),
        period_ns: (dt * 1e9).round() as u64,
        ..LoopConfig::default()
    })?;
    let mut samples: Vec<Sample> = Vec::with_capacity(releases as usize);
    let mut frames = Vec::new();
    let mut abar_times_s = Vec::new();
    let mut last_faults = crate::bus::FaultBits::NONE;
    let mut rolled_over_at_s = None;
    let mut abar_sent_before = 0;
    let (mut plant_log, mut ecu_log) = (LogSink::none(), LogSink::none());
    let mut handler = |t: &TickInfo, _: &mut LogSink<()>| {
        let mut flow = Flow::Continue;
        if t.index.is_multiple_of(every) {
            let ecu_tick = TickInfo {
                index: t.index / every,
                release: t.release / every,
                period_ns: t.period_ns * every,
                ..*t
            };
            flow = ecu.tick(&ecu_tick, &mut ecu_log);
        }
        let abar_sent = abar.map_or(0, |k| ecu.sent(k));
        let record = plant.step(t, &mut plant_log);
        last_faults = record.faults;
        // Every step the model ran: the running ones and the one that rolled over (it leaves
        // the plant Faulted); idle, paused and frozen ticks repeat a model time.
        if record.mode != crate::plant::PlantMode::Idle
            && push_sample(&mut samples, record.model_time_s, record.out)
        {
            abar_times_s.clear();
            rolled_over_at_s = None;
        }
        if rolled_over_at_s.is_none() && record.faults.contains(crate::bus::FaultBits::ROLLOVER) {
            rolled_over_at_s = Some(record.model_time_s);
        }
        for _ in abar_sent_before..abar_sent {
            abar_times_s.push(record.model_time_s);
        }
        abar_sent_before = abar_sent;
        while let Some(Ok(Some(r))) = monitor.as_mut().map(|m| m.recv()) {
            if let Event::Frame(f) = r.event {
                frames.push((t.wake_ns, f));
            }
        }
        flow
    };
    runner.run(&mut handler, &mut LogSink::none(), &AtomicBool::new(false));
    let round_trip_us = ecu.latency().percentiles();
    let incomplete = match ecu.error() {
        Some(e) => Some(e.to_string()),
        None if !ecu.is_complete() => Some(format!(
            "the run did not reach its duration of {} s",
            case.duration_s
        )),
        None => None,
    };
    let counters = plant.plant.counters();
    let rejected = RejectKind::ALL
        .iter()
        .map(|k| (k.name().to_owned(), counters.rx.rejected(*k)))
        .collect();
    Ok(CaseRun {
        record: RunRecord {
            samples,
            abar_times_s,
            faults: counters.faults_seen | last_faults,
            rejected,
            ecu_timeouts: (0..profile.ecu().messages.len())
                .map(|k| counters.ecu.timeouts(k))
                .sum(),
            ecu_rejected: RejectKind::ALL
                .iter()
                .map(|k| (k.name().to_owned(), counters.ecu.rejected(*k)))
                .collect(),
            round_trip_us,
            rollover_roll_rad,
            seats,
            rolled_over_at_s,
            timeouts: plant
                .plant
                .profile()
                .inputs()
                .iter()
                .enumerate()
                .map(|(k, m)| (m.name().to_owned(), counters.rx.timeouts(k)))
                .collect(),
            unmeasured: Vec::new(),
        },
        frames,
        incomplete,
        timing: None,
        bus: channel.to_owned(),
    })
}
