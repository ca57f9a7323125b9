//! The ECU's own messages end to end (`[ecu] node = "PSCM"` of `hil-config/bus/ford-pscm.toml`):
//! a steering module that sends all its messages, as the DBC schedules them, over the in-process
//! virtual bus to the plant on a manual clock (lockstep: no real time), then stops one message
//! the plant reads no signal of. The plant reports that message missing within its timeout (five
//! of its 20 ms periods), not before, and no other.

mod common;

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use rollplant::bus::quantity::{Input, InputValues, OutputValues};
use rollplant::bus::restbus::Sender;
use rollplant::bus::{BusProfile, FaultBits};
use rollplant::can::transport::{IdFilter, Transport, VirtualBus};
use rollplant::config::load_plant;
use rollplant::model::{Vehicle, VehicleParams};
use rollplant::plant::{EcuMessageCount, LogRecord, Plant, PlantOnBus, TickRecord, command_filter};
use rollplant::rt::{LogSink, LoopConfig, TickInfo, lockstep_runner};

const RELEASES: u64 = 3_000;
/// The ECU sends its last EPAS_INFO at or before this tick.
const STOP_AT: u64 = 1_500;
const STOPPED: &str = "EPAS_INFO";

#[test]
fn an_ecu_that_stops_one_unmapped_message_is_reported_within_its_timeout() {
    let path = common::repo().join("hil-config/bus/ford-pscm.toml");
    let profile = Arc::new(BusProfile::load(Some(&path)).unwrap());
    let ecu = profile.ecu();
    let stopped = ecu
        .messages
        .iter()
        .position(|w| w.map.name() == STOPPED)
        .unwrap();
    let timeout = ecu.messages[stopped].timeout.unwrap();
    assert_eq!(
        timeout,
        Duration::from_millis(100),
        "5 x GenMsgCycleTime 20 ms"
    );
    assert!(
        profile.inputs()[0].carries(Input::RoadWheelAngle.index()),
        "SteeringPinion_Data is the command"
    );
    let stopped_id = ecu.messages[stopped].map.id();

    let channel = "ecu-messages-test";
    let plant = Plant::new(
        Vehicle::new(VehicleParams::paper()),
        Arc::clone(&profile),
        load_plant(None).unwrap(),
    );
    let plant_end = VirtualBus::open(Some(channel), &command_filter(&profile));
    let mut on_bus = PlantOnBus::timed_at_read(plant, Box::new(plant_end));
    let mut ecu_bus = VirtualBus::open(Some(channel), &IdFilter::only(&[]));
    let mut sender = Sender::new(&ecu.schedule, Duration::from_millis(1));
    let steer = &profile.inputs()[0];
    let steer_every = steer.period().as_millis() as u64;
    let mut command = InputValues::default();
    command.set(Input::RoadWheelAngle, 2.0);

    let mut runner = lockstep_runner(&LoopConfig {
        releases: Some(RELEASES),
        ..LoopConfig::default()
    })
    .unwrap();
    let mut last_sent = None;
    let mut records: Vec<TickRecord> = Vec::new();
    let mut timeouts_at: Vec<(u64, u64)> = Vec::new();
    let mut handler = |t: &TickInfo, log: &mut LogSink<LogRecord>| {
        let k = t.index;
        // The ECU's tick: its command every 10 ms, its other messages as the DBC says, but
        // EPAS_INFO from STOP_AT on.
        if k.is_multiple_of(steer_every) {
            ecu_bus
                .send(&steer.encode(&command.0, k / steer_every, 0))
                .unwrap();
        }
        sender.send_due(k, &OutputValues::default(), &mut |f| {
            if f.can_id() == stopped_id {
                if k > STOP_AT {
                    return;
                }
                last_sent = Some(k);
            }
            ecu_bus.send(f).unwrap();
        });
        let record = on_bus.step(t, log);
        let n = on_bus.plant.counters().ecu.timeouts(stopped);
        if timeouts_at.last().map_or(0, |&(_, m)| m) != n {
            timeouts_at.push((k, n));
        }
        records.push(record);
        rollplant::rt::Flow::Continue
    };
    runner.run(&mut handler, &mut LogSink::none(), &AtomicBool::new(false));

    let last_sent = last_sent.unwrap();
    assert!(
        last_sent + 20 > STOP_AT,
        "last {STOPPED} at tick {last_sent}"
    );
    let timeout_ticks = timeout.as_millis() as u64;
    // Missing at the first step more than its timeout after the last frame: within its
    // timeout and one tick, and not before.
    assert_eq!(
        timeouts_at,
        [(last_sent + timeout_ticks + 1, 1)],
        "last frame at tick {last_sent}"
    );
    // The fault bit: raised in the status window it happened in (the plant's faults seen are
    // the closed windows', every 100 ms), never before.
    let missing_from = last_sent + timeout_ticks + 1;
    let first_missing = records
        .iter()
        .find(|r| r.faults.contains(FaultBits::ECU_MESSAGE_MISSING))
        .map(|r| r.tick)
        .unwrap();
    assert!(
        (missing_from..missing_from + 100).contains(&first_missing),
        "EcuMessageMissing first at tick {first_missing}, missing from {missing_from}"
    );
    for r in &records {
        assert!(
            !r.faults.contains(FaultBits::ECU_MESSAGE_INVALID),
            "{:?}",
            r.faults
        );
        // The command was never missing.
        assert!(
            !r.faults.contains(FaultBits::COMMAND_TIMEOUT),
            "{:?}",
            r.faults
        );
    }
    let counters = on_bus.plant.counters();
    let counts = EcuMessageCount::of(&profile, &counters.ecu);
    for (k, c) in counts.iter().enumerate() {
        assert!(c.rejected.is_empty(), "{}", c.text());
        let w = &ecu.messages[k];
        if k == stopped {
            assert_eq!(c.timeouts, 1, "{}", c.text());
            // 20 ms from its phase to STOP_AT; the first is held (counter synchronising) only
            // for a protected message, which EPAS_INFO is not.
            assert_eq!(c.accepted, last_sent / 20 + 1, "{}", c.text());
        } else {
            assert_eq!(c.timeouts, 0, "{}", c.text());
            if let Some(p) = w.map.period().as_millis().checked_sub(0).filter(|&p| p > 0) {
                // Every cyclic message arrived about every period for 3 s (less the held one).
                let want = RELEASES / p as u64;
                assert!(
                    c.accepted + 2 >= want && c.accepted <= want + 1,
                    "{}: {} accepted, about {want} expected",
                    c.name,
                    c.accepted
                );
            }
        }
    }
    assert_eq!(counters.rx.rejected_total(), 0, "{:?}", counters.rx);
    let text = counts
        .iter()
        .map(EcuMessageCount::text)
        .collect::<Vec<_>>()
        .join("; ");
    assert!(text.contains("EPAS_INFO accepted"), "{text}");
}
