//! The plant on the loop with an injected clock: after a stall it catches up (every step run,
//! a ROLL_STATE for each) and raises RealTimeViolation only when the stall is beyond the bound.

mod common;

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use common::bus::{Bus, Status};
use rollplant::bus::FaultBits;
use rollplant::can::transport::{IdFilter, Transport, VirtualBus};
use rollplant::config::load_plant;
use rollplant::model::{Vehicle, VehicleParams};
use rollplant::plant::{
    LogRecord, OverrunSetting, Plant, PlantOnBus, command_filter, overrun_policy,
};
use rollplant::rt::{LogSink, LoopConfig, LoopStats, TickHandler, TickInfo, lockstep_runner};

const P: u64 = 1_000_000;
const RELEASES: u64 = 600;
const STALL_AT: u64 = 250;

struct Run {
    stats: LoopStats,
    /// (release of the tick that sent it, status) of every PLANT_STATUS.
    statuses: Vec<(u64, Status)>,
    roll_states: u64,
    /// The releases of the ticks that re-anchored.
    reanchored_at: Vec<u64>,
}

/// The plant of the shipped settings with `overrun` on a virtual bus, on a manual clock that
/// wakes `stall_ns` late for release `STALL_AT`.
fn run(overrun: OverrunSetting, stall_ns: u64, channel: &str) -> Run {
    let bus = Bus::new();
    let mut settings = load_plant(None).unwrap();
    settings.overrun = overrun;
    let plant = Plant::new(
        Vehicle::new(VehicleParams::paper()),
        Arc::clone(&bus.profile),
        settings,
    );
    let plant_end = VirtualBus::open(Some(channel), &command_filter(&bus.profile));
    let mut ecu = VirtualBus::open(Some(channel), &IdFilter::all());
    let mut on_bus = PlantOnBus::timed_at_read(plant, Box::new(plant_end));
    let config = LoopConfig {
        releases: Some(RELEASES),
        overrun: overrun_policy(overrun, P),
        ..LoopConfig::default()
    };
    let mut runner = lockstep_runner(&config).unwrap();
    let clock = runner.clock().clone();
    let (mut statuses, mut roll_states, mut reanchored_at) = (Vec::new(), 0, Vec::new());
    let mut handler = |t: &TickInfo, log: &mut LogSink<LogRecord>| {
        if t.release + 1 == STALL_AT {
            clock.delay_next_wake(stall_ns);
        }
        if t.reanchored {
            reanchored_at.push(t.release);
        }
        let flow = on_bus.tick(t, log);
        while let Ok(Some(r)) = ecu.recv() {
            if let rollplant::can::transport::Event::Frame(f) = r.event {
                if let Some(s) = bus.status(&f) {
                    statuses.push((t.release, s));
                }
                roll_states += u64::from(bus.roll(&f).is_some());
            }
        }
        flow
    };
    runner.run(&mut handler, &mut LogSink::none(), &AtomicBool::new(false));
    Run {
        stats: runner.into_stats(),
        statuses,
        roll_states,
        reanchored_at,
    }
}

fn violations(r: &Run) -> Vec<u64> {
    r.statuses
        .iter()
        .filter(|(_, s)| s.faults.contains(FaultBits::REAL_TIME_VIOLATION))
        .map(|(release, _)| *release)
        .collect()
}

#[test]
fn a_stall_within_the_bound_is_caught_up_without_a_fault() {
    // 20.5 ms late: 20 steps overdue, within the 50 ms bound.
    let r = run(
        OverrunSetting::CatchUp { max_s: 0.05 },
        20 * P + P / 2,
        "catch-up-within",
    );
    let s = &r.stats;
    assert_eq!(
        (s.ticks, s.caught_up, s.skipped, s.reanchors),
        (RELEASES, 20, 0, 0)
    );
    assert_eq!(
        s.model_time_ns, s.wall_time_ns,
        "model time is wall time at the end"
    );
    assert_eq!(
        r.roll_states, RELEASES,
        "a ROLL_STATE for every step, caught up or not"
    );
    assert!(violations(&r).is_empty(), "{:?}", violations(&r));
    // No ECU: its commands are waiting, not timed out, so no status carries a fault (the test
    // beyond the bound shows the fault word decoded, with RealTimeViolation in its window).
    assert!(
        r.statuses.iter().all(|(_, s)| s.faults == FaultBits::NONE),
        "{:?}",
        r.statuses
    );
}

#[test]
fn a_stall_beyond_the_bound_reanchors_and_raises_real_time_violation_in_its_window() {
    // 120.5 ms late: 120 steps overdue; 50 are caught up, 70 skipped.
    let r = run(
        OverrunSetting::CatchUp { max_s: 0.05 },
        120 * P + P / 2,
        "catch-up-beyond",
    );
    let s = &r.stats;
    assert_eq!((s.caught_up, s.skipped, s.reanchors), (50, 70, 1));
    assert_eq!(s.ticks, RELEASES - 70);
    assert_eq!(
        s.wall_time_ns - s.model_time_ns,
        70 * P,
        "model time lags by the skip"
    );
    assert_eq!(r.reanchored_at, vec![STALL_AT]);
    // The status after the re-anchoring tick carries the fault, and only that one.
    let first_after = r
        .statuses
        .iter()
        .find(|(release, _)| *release >= STALL_AT)
        .map(|(release, _)| *release)
        .unwrap();
    assert_eq!(violations(&r), vec![first_after]);
}

#[test]
fn the_skip_policy_skips_without_a_fault() {
    let r = run(OverrunSetting::Skip, 120 * P + P / 2, "catch-up-skip");
    let s = &r.stats;
    assert_eq!((s.caught_up, s.skipped, s.reanchors), (0, 120, 0));
    assert_eq!(s.ticks, RELEASES - 120);
    assert!(violations(&r).is_empty());
}
