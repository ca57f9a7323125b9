//! The plant judges and applies commands by their arrival times, on an injected clock: a stall
//! followed by a backlog is caught up step by step, each step applying what had arrived by its
//! own release time, with no Flood, no CounterJump and no timeout; within one step the newest
//! valid command wins.

mod common;

use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

use common::bus::Bus;
use rollplant::bus::FaultBits;
use rollplant::bus::supervision::RejectKind;
use rollplant::can::Frame;
use rollplant::can::transport::{
    Counters, Event, Interface, Received, RecvError, SendError, Transport,
};
use rollplant::config::load_plant;
use rollplant::model::{Vehicle, VehicleParams};
use rollplant::plant::{LogRecord, OverrunSetting, Plant, PlantOnBus, TickRecord, overrun_policy};
use rollplant::rt::{Clock, Flow, LogSink, LoopConfig, ManualClock, TickInfo, lockstep_runner};

const MS: u64 = 1_000_000;

/// A bus whose frames arrive at scripted times on the loop's (manual) clock: `recv` hands out
/// those that have arrived by the clock's now, as a kernel queue would after a stall.
struct ScriptedBus {
    clock: ManualClock,
    frames: Vec<(u64, Frame)>,
    next: usize,
    counters: Counters,
}

impl Transport for ScriptedBus {
    fn recv_within(&mut self, _junk: &mut u32) -> Result<Option<Received>, RecvError> {
        let Some(&(arrival_ns, frame)) = self.frames.get(self.next) else {
            return Ok(None);
        };
        if arrival_ns > self.clock.now_ns() {
            return Ok(None);
        }
        self.next += 1;
        self.counters.frames_in += 1;
        Ok(Some(Received {
            event: Event::Frame(frame),
            timestamp: None,
            arrival_ns,
        }))
    }

    fn send(&mut self, _frame: &Frame) -> Result<(), SendError> {
        Ok(())
    }

    fn counters(&self) -> Counters {
        self.counters
    }

    fn interface(&self) -> Interface {
        Interface::Virtual
    }
}

const STALL_AT: u64 = 300;
const RELEASES: u64 = 400;

/// The steering the ECU sends in ms `k`: 0 deg before the stall, then 1, 2, ... 10 deg.
fn angle_of(k: u64) -> f64 {
    (k + 1).saturating_sub(STALL_AT).min(10) as f64
}

/// STEER_CMD every 1 ms, arriving half a period after each release (counter k mod 16), with a
/// 10.3 ms stall of the plant at release STALL_AT; `timed_at_read` as the plant did before
/// arrival times; `others` are more frames at their arrival times. Returns the tick records by
/// release.
fn run(timed_at_read: bool, others: &[(u64, Frame)]) -> (Vec<(TickInfo, TickRecord)>, Plant) {
    let bus = Bus::new();
    let settings = load_plant(None).unwrap();
    assert!(matches!(settings.overrun, OverrunSetting::CatchUp { .. }));
    let plant = Plant::new(
        Vehicle::new(VehicleParams::paper()),
        Arc::clone(&bus.profile),
        settings,
    );
    let config = LoopConfig {
        releases: Some(RELEASES),
        overrun: overrun_policy(settings.overrun, MS),
        ..LoopConfig::default()
    };
    let mut runner = lockstep_runner(&config).unwrap();
    let clock = runner.clock().clone();
    let mut frames: Vec<_> = (0..RELEASES)
        .map(|k| (k * MS + MS / 2, bus.steer(angle_of(k), k % 16)))
        .chain(others.iter().copied())
        .collect();
    frames.sort_by_key(|&(arrival, _)| arrival);
    let scripted = ScriptedBus {
        clock: clock.clone(),
        frames,
        next: 0,
        counters: Counters::default(),
    };
    let mut on_bus = if timed_at_read {
        PlantOnBus::timed_at_read(plant, Box::new(scripted))
    } else {
        PlantOnBus::new(plant, Box::new(scripted))
    };
    let records = Mutex::new(Vec::new());
    let mut handler = |t: &TickInfo, log: &mut LogSink<LogRecord>| {
        if t.release + 1 == STALL_AT {
            clock.delay_next_wake(10 * MS + 3 * MS / 10);
        }
        let r = on_bus.step(t, log);
        records.lock().unwrap().push((*t, r));
        Flow::Continue
    };
    runner.run(&mut handler, &mut LogSink::none(), &AtomicBool::new(false));
    (records.into_inner().unwrap(), on_bus.plant)
}

#[test]
fn catch_up_steps_apply_the_commands_that_had_arrived_by_their_release_times() {
    let (records, plant) = run(false, &[]);
    let stalled: Vec<_> = records
        .iter()
        .filter(|(t, _)| (STALL_AT..=STALL_AT + 10).contains(&t.release))
        .collect();
    assert_eq!(stalled.len(), 11);
    // All eleven ran at one wake-up, 10.3 ms after release STALL_AT: the late tick and ten
    // catch-up steps.
    assert!(
        stalled
            .iter()
            .all(|(t, _)| t.wake_ns == stalled[0].0.wake_ns)
    );
    assert_eq!(stalled.iter().filter(|(t, _)| t.catch_up).count(), 10);
    for (t, r) in &stalled {
        let k = t.release - STALL_AT;
        let applied_deg = r.inputs.road_wheel_angle.to_degrees();
        assert!(
            (applied_deg - k as f64).abs() < 1e-9,
            "step {k} after the stall applied {applied_deg} deg, not {k}"
        );
        assert!(!r.steer_timed_out, "step {k}: timed out");
    }
    // Every command after the first (held to prove the counter alive) accepted: no Flood, no
    // CounterJump, no timeout after start.
    let c = plant.counters();
    assert_eq!(c.rx.rejected_total(), 0, "{:?}", c.rx);
    assert_eq!(c.rx.rejected(RejectKind::Flood), 0);
    // The first was held; the last arrives after the last release.
    assert_eq!(c.rx.accepted(0), RELEASES - 2);
    assert_eq!(c.rx.timeouts(0), 0);
    // The last tick's angle: the rule's last.
    let (_, last) = records.last().unwrap();
    assert!((last.inputs.road_wheel_angle.to_degrees() - 10.0).abs() < 1e-9);
}

/// The control: timed at the read (what the plant did before), the late tick reads the whole
/// backlog at once and applies its newest (10 deg) in the first step, and the flood limit is
/// what keeps the backlog from being worse. This shows the test above can fail.
#[test]
fn timed_at_the_read_the_whole_backlog_lands_in_the_first_step() {
    let (records, _) = run(true, &[]);
    let (_, first) = records.iter().find(|(t, _)| t.release == STALL_AT).unwrap();
    assert!((first.inputs.road_wheel_angle.to_degrees() - 10.0).abs() < 1e-9);
}

#[test]
fn within_one_step_the_newest_valid_command_wins() {
    let bus = Bus::new();
    let settings = load_plant(None).unwrap();
    let mut plant = Plant::new(
        Vehicle::new(VehicleParams::paper()),
        Arc::clone(&bus.profile),
        settings,
    );
    // Proof of life, then three frames read in one step: 2 deg, 3 deg, and a corrupt 7 deg.
    plant.receive(&bus.steer(1.0, 0), MS);
    plant.receive(&bus.steer(1.0, 1), 2 * MS);
    plant.receive(&bus.steer(2.0, 2), 3 * MS);
    plant.receive(&bus.steer(3.0, 3), 3 * MS + 100_000);
    let mut bad = [0u8; 8];
    bad.copy_from_slice(bus.steer(7.0, 4).data());
    bad[7] ^= 0x5A;
    plant.receive(&Frame::new(0x100, &bad).unwrap(), 3 * MS + 200_000);
    let r = plant.tick(4 * MS, Default::default(), &mut |_| {});
    assert!(
        (r.inputs.road_wheel_angle.to_degrees() - 3.0).abs() < 1e-9,
        "{} deg",
        r.inputs.road_wheel_angle.to_degrees()
    );
    assert_eq!(plant.counters().rx.rejected(RejectKind::BadChecksum), 1);
}

/// A frame on one of the plant's own output IDs that arrived during a stall is a conflict from
/// the catch-up step whose release time it precedes, not before: the plant's PLANT_HEALTH of
/// the steps before it says nothing of a node that had not yet sent.
#[test]
fn a_conflicting_frame_that_arrived_during_a_stall_is_seen_by_the_step_it_precedes() {
    let arrival = (STALL_AT + 5) * MS + MS / 4;
    let other_plant = Frame::new(0x200, &[0; 8]).unwrap();
    let (records, plant) = run(false, &[(arrival, other_plant)]);
    let conflict = |t: &TickInfo, r: &TickRecord| {
        let seen = r.faults.contains(FaultBits::BUS_CONFLICT);
        assert_eq!(seen, t.release > STALL_AT + 5, "release {}", t.release);
        seen
    };
    let seen = records.iter().filter(|(t, r)| conflict(t, r)).count();
    assert!(seen > 0);
    assert!(
        plant
            .counters()
            .faults_seen
            .contains(FaultBits::BUS_CONFLICT)
    );
}

/// The steering stops after release `LAST_STEER`; the step 50 ms after the one that applied the
/// last command wakes 400 ns late. The plant's clock reads whole microseconds, so that step is
/// not yet a timeout (a gap of exactly 50 ms) and the next one is; the candump log of the run,
/// with a wall-clock offset that is not a whole microsecond, replays bit for bit. Before the
/// plant's times were whole microseconds the run timed out a step earlier than its log said (a
/// loaded run of tests/python_ecu_vw_mlb.rs: 3 of 3979 frames differed after the ECU stopped,
/// the steering ramping to zero from one step apart).
#[test]
fn a_timeout_that_hinges_on_less_than_a_microsecond_replays_from_the_log() {
    use rollplant::can::candump::read_log;
    use rollplant::commands::recorder::CandumpFile;
    use rollplant::plant::{SteerFallback, replay};
    const LAST_STEER: u64 = 100;
    const LATE_WAKE: u64 = LAST_STEER + 1 + 50;
    let bus = Bus::new();
    let mut settings = load_plant(None).unwrap();
    settings.steer_fallback = SteerFallback::RampToZero {
        rate: 20f64.to_radians(),
    };
    let new_plant = || {
        Plant::new(
            Vehicle::new(VehicleParams::paper()),
            Arc::clone(&bus.profile),
            settings,
        )
    };
    let config = LoopConfig {
        releases: Some(200),
        overrun: overrun_policy(settings.overrun, MS),
        ..LoopConfig::default()
    };
    let mut runner = lockstep_runner(&config).unwrap();
    let clock = runner.clock().clone();
    let scripted = ScriptedBus {
        clock: clock.clone(),
        frames: (0..=LAST_STEER)
            .map(|k| (k * MS + MS / 2, bus.steer(5.0, k % 16)))
            .collect(),
        next: 0,
        counters: Counters::default(),
    };
    let mut on_bus = PlantOnBus::new(new_plant(), Box::new(scripted));
    let path = std::env::temp_dir().join(format!("rollplant-sub-us-{}.log", std::process::id()));
    // CLOCK_REALTIME minus CLOCK_MONOTONIC is any number of ns.
    let mut log = CandumpFile::create(&path, "vcan0", 1_700_000_000_123_456_100).unwrap();
    let mut ticks = Vec::new();
    let (sink, logger) = rollplant::rt::spawn_logger(
        4096,
        std::time::Duration::from_micros(100),
        move |r: LogRecord| match r {
            LogRecord::FrameIn(ns, f) => log
                .write(ns, f, Some(rollplant::can::candump::Direction::Received))
                .unwrap(),
            LogRecord::FrameOut(ns, f) => log
                .write(ns, f, Some(rollplant::can::candump::Direction::Transmitted))
                .unwrap(),
            _ => {}
        },
    )
    .unwrap();
    let mut handler = |t: &TickInfo, log: &mut LogSink<LogRecord>| {
        if t.release + 1 == LATE_WAKE {
            clock.delay_next_wake(400);
        }
        let r = on_bus.step(t, log);
        ticks.push((t.release, t.wake_ns, r.steer_timed_out));
        Flow::Continue
    };
    let mut sink = sink;
    runner.run(&mut handler, &mut sink, &AtomicBool::new(false));
    assert_eq!(sink.dropped(), 0);
    drop(sink);
    logger.join().unwrap();
    let lines = read_log(std::io::BufReader::new(std::fs::File::open(&path).unwrap())).unwrap();
    std::fs::remove_file(&path).unwrap();
    let report = replay(&mut new_plant(), &lines).unwrap();
    assert_eq!(report.ticks, 200);
    assert_eq!(report.mismatch_count, 0, "{:?}", report.mismatches);
    // The late step woke 50 ms and 400 ns after the step that applied the last command; the
    // timeout is the step after it.
    let late = ticks.iter().find(|t| t.0 == LATE_WAKE).unwrap();
    assert_eq!(late.1, LATE_WAKE * MS + 400, "{late:?}");
    let first = ticks.iter().find(|t| t.2).unwrap();
    assert_eq!(first.0, LATE_WAKE + 1, "the first timed-out step");
}
