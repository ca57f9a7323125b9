//! After start-up, encoding, decoding, supervising and the plant's whole tick never allocate:
//! what the 1 kHz loop does is counted by a global allocator that tallies this thread's
//! allocations.

mod common;

use std::sync::Arc;

use common::alloc_count::allocations;
use common::bus::Bus;
use rollplant::bus::BusProfile;
use rollplant::bus::quantity::{Input, InputValues, Output, OutputValues};
use rollplant::bus::supervision::{RxConfig, RxSupervisor};
use rollplant::can::Frame;
use rollplant::config::load_plant;
use rollplant::model::{Vehicle, VehicleParams};
use rollplant::plant::{Plant, TickTiming};

#[global_allocator]
static GLOBAL: common::alloc_count::Counting = common::alloc_count::Counting;

/// One loop tick's worth of codec work at tick `i` on the default bus; returns a value so
/// nothing is optimised out.
fn tick(bus: &Bus, sup: &mut RxSupervisor, i: u64) -> u64 {
    let now = i * 1_000_000;
    let c = i % 16;
    let angle = (i as f64 * 0.01).sin() * 30.0;
    let mut sum = 0u64;
    // What the ECU sends, good and bad, through the supervisor.
    let steer = bus.steer(
        if i.is_multiple_of(50) { 90.0 } else { angle },
        if i.is_multiple_of(70) { c + 3 } else { c },
    );
    let abar = bus.abar(100.0, -100.0, c);
    let ctrl = bus.ctrl(1.0, 72.0, 2.0);
    let junk = Frame::new(0x100, &[0xFF; 5]).unwrap();
    let unknown = Frame::new(0x7AB, &[1, 2, 3]).unwrap();
    for f in [&steer, &abar, &ctrl, &junk, &unknown, &steer] {
        match sup.accept(f, now) {
            Ok(_) => sum += 1,
            Err(r) => sum += r.kind() as u64,
        }
    }
    sup.note_error_frames(i % 2);
    sup.check_timeouts(now, |k| sum += k as u64);
    // What the plant publishes, and the bench decodes.
    let mut out = OutputValues::default();
    for (k, q) in Output::ALL.iter().enumerate() {
        out.set(*q, (i as f64 * 0.37 + k as f64).sin() * 100.0);
    }
    for (k, m) in bus.profile.outputs().iter().enumerate() {
        let f = m.encode(&out.0, i + k as u64, 0);
        let mut back = OutputValues::default();
        sum += u64::from(m.decode(&f, &mut back.0).is_ok());
        sum += u64::from(bus.profile.decode_output(&f).is_some());
    }
    sum += u64::from(sup.take_window_faults().bits());
    sum
}

#[test]
fn the_codec_and_supervision_do_not_allocate() {
    let bus = Bus::new();
    let mut sup = RxSupervisor::new(&bus.profile, RxConfig::default());
    sup.set_required(0, true, 0);
    let start_up = allocations();
    assert!(start_up > 0, "the counting allocator is not in use");

    let before = allocations();
    let mut sum = 0;
    for i in 0..5_000 {
        sum += tick(&bus, &mut sup, i);
    }
    let during = allocations() - before;
    assert_eq!(
        during, 0,
        "{during} allocations in 5000 ticks (checksum {sum})"
    );
    // The ticks did the work they claim: good, bad and unknown frames were all seen.
    let counts = sup.counts();
    assert!(counts.accepted(0) > 4_000);
    assert!(counts.rejected_total() > 10_000);
}

/// The plant's whole tick (receive, supervise, model step, publish) on `profile`, fed by
/// frames of every input message: no allocation after start-up.
fn plant_ticks_do_not_allocate(profile: Arc<BusProfile>) {
    let mut plant = Plant::new(
        Vehicle::new(VehicleParams::paper()),
        Arc::clone(&profile),
        load_plant(None).unwrap(),
    );
    let rule = rollplant::maneuver::named("paper-fig5").unwrap();
    let mut values = InputValues::default();
    values.set(Input::SpeedSetpoint, 75.0);
    values.set(Input::BarMode, 2.0);
    values.set(Input::RunCommand, 1.0);
    values.set(Input::BarTorqueFront, 10.0);
    values.set(Input::BarTorqueRear, -10.0);
    // Faults set over the bus mid-run (where the profile leaves FAULT_CTRL's ID free).
    let faults = plant.allow_fault_injection().is_ok();
    let fault_frames = |i: u64| -> Vec<Frame> {
        use rollplant::plant::fault_ctrl::FaultCtrl;
        use rollplant::plant::inject::FaultKind;
        let set = |slot, kind, target, value| FaultCtrl::Set {
            slot,
            kind,
            target,
            value,
        };
        let when = |slot, start_ms, duration_ms| FaultCtrl::Schedule {
            slot,
            start_ms,
            duration_ms,
        };
        let roll = Output::RollAngle.index() as u16;
        match i {
            500 => vec![set(0, FaultKind::Bias, roll, 2.0), when(0, 600, 300)],
            1000 => vec![set(1, FaultKind::Latency, 0, 20.0), when(1, 1000, 0)],
            1500 => vec![set(2, FaultKind::TorqueLag, 0, 0.2), when(2, 1500, 500)],
            2000 => vec![FaultCtrl::Clear { slot: 1 }],
            _ => vec![],
        }
        .iter()
        .map(FaultCtrl::encode)
        .collect()
    };
    let fault_frames: Vec<Vec<Frame>> = (0..3_000)
        .map(|i| if faults { fault_frames(i) } else { vec![] })
        .collect();
    let mut sent = 0u64;
    let mut restbus_ids: Vec<u32> = profile
        .restbus()
        .messages
        .iter()
        .map(|m| m.id.raw())
        .collect();
    restbus_ids.sort_unstable();
    let mut restbus_frames = 0u64;
    // The ECU's own messages ([ecu]), as the DBC schedules them: supervised on every tick.
    let mut ecu_sender = rollplant::bus::restbus::Sender::new(
        &profile.ecu().schedule,
        std::time::Duration::from_millis(1),
    );
    let no_values = OutputValues::default();
    let before = allocations();
    for i in 0..3_000u64 {
        for f in &fault_frames[i as usize] {
            plant.receive(f, i * 1_000_000);
        }
        ecu_sender.send_due(i, &no_values, &mut |f| plant.receive(f, i * 1_000_000));
        values.set(
            Input::RoadWheelAngle,
            rule.angle_at(i as f64 * 1e-3).to_degrees(),
        );
        // Each input message at its own period, its counter stepping by one.
        for m in profile.inputs() {
            let every = (m.period().as_millis() as u64).max(1);
            if i.is_multiple_of(every) {
                plant.receive(&m.encode(&values.0, i / every, 0), i * 1_000_000);
            }
        }
        plant.tick(i * 1_000_000, TickTiming::default(), &mut |f| {
            sent += f.len() as u64;
            restbus_frames += u64::from(restbus_ids.binary_search(&f.can_id().raw()).is_ok());
        });
    }
    let during = allocations() - before;
    assert_eq!(
        during,
        0,
        "{during} allocations in 3000 plant ticks on {}",
        profile.file()
    );
    assert!(sent > 0);
    // Every cyclic restbus message fast enough for 3 s went out.
    let want = profile
        .restbus()
        .messages
        .iter()
        .filter(|m| m.period.is_some_and(|p| p.as_secs_f64() <= 2.0))
        .count() as u64;
    assert!(
        restbus_frames >= want,
        "{restbus_frames} restbus frames, {want} messages"
    );
    // Every cyclic message of the ECU's was accepted, none rejected, none missing.
    let ecu = plant.counters().ecu;
    for (k, w) in profile.ecu().messages.iter().enumerate() {
        if !w.map.period().is_zero() && w.map.period().as_secs_f64() <= 2.0 {
            assert!(ecu.accepted(k) > 0, "{} never accepted", w.map.name());
        }
        assert_eq!(ecu.timeouts(k), 0, "{} missing", w.map.name());
    }
    assert_eq!(ecu.rejected_total(), 0, "{ecu:?}");
    let steer_every = profile.inputs()[0].period().as_millis() as u64;
    let rx = plant.counters().rx;
    // The first steering frame is held until the second shows its counter advancing.
    assert_eq!(rx.accepted(0), 3_000 / steer_every - 1, "{rx:?}");
    assert_eq!(rx.rejected_total(), 0, "{rx:?}");
    if faults {
        // The roll bias's two frames name an output this profile may not carry.
        let roll = profile
            .outputs()
            .iter()
            .any(|m| m.carries(Output::RollAngle.index()));
        assert_eq!(
            plant.counters().fault_ctrl.applied,
            if roll { 7 } else { 5 }
        );
    }
    assert!(
        plant.state().roll.abs() > 0.01,
        "the plant was steered: roll {} rad, steering {} rad",
        plant.state().roll,
        plant.inputs().road_wheel_angle
    );
}

#[test]
fn the_plant_tick_does_not_allocate_on_the_default_bus() {
    plant_ticks_do_not_allocate(Bus::new().profile);
}

#[test]
fn the_plant_tick_does_not_allocate_on_a_vehicle_database() {
    // ford-pscm: with its restbus of 232 messages, five of them carrying plant quantities, and
    // the PSCM's 6 other messages supervised ([ecu] node).
    for name in ["vw-mlb.toml", "hyundai-2015-ccan.toml", "ford-pscm.toml"] {
        let path = common::repo().join("hil-config/bus").join(name);
        plant_ticks_do_not_allocate(Arc::new(BusProfile::load(Some(&path)).unwrap()));
    }
}

/// Disturbances on restbus messages (vw-mlb's restbus): every message fault kind, set over
/// FAULT_CTRL mid-run (a checksum fault with a frame count) and scheduled as a suite does, and
/// the restbus frames they disturb: no allocation in 3,000 ticks, and the faults did act.
#[test]
fn restbus_disturbances_do_not_allocate() {
    use rollplant::plant::fault_ctrl::FaultCtrl;
    use rollplant::plant::inject::{ChecksumFault, Fault, FaultKind, Injector, Scheduled};
    let path = common::repo().join("hil-config/bus/vw-mlb.toml");
    let profile = Arc::new(BusProfile::load(Some(&path)).unwrap());
    let mut plant = Plant::new(
        Vehicle::new(VehicleParams::paper()),
        Arc::clone(&profile),
        load_plant(None).unwrap(),
    );
    let k = |name: &str| profile.sent_message_named(name).unwrap();
    let id = |name: &str| profile.sent_message(k(name)).unwrap().id.raw() as u16;
    // Scheduled from the start, as a suite's: one of each kind the slots do not cover.
    let window = |fault, from_step, to_step| Scheduled {
        fault,
        from_step,
        to_step,
    };
    plant.inject(Injector::new(
        vec![
            window(Fault::Freeze(k("Motor_03"), true), 100, 400),
            window(
                Fault::Checksum(k("ESP_05"), ChecksumFault::Freeze, 0),
                100,
                400,
            ),
            window(
                Fault::Checksum(k("Klemmen_Status_01"), ChecksumFault::Value(3), 0),
                0,
                3_000,
            ),
            window(
                Fault::Counter(
                    k("Getriebe_03"),
                    rollplant::plant::inject::CounterFault::Jump(2),
                ),
                500,
                900,
            ),
        ],
        1,
    ));
    plant.allow_fault_injection().unwrap();
    let set = |slot, kind, target, value| FaultCtrl::Set {
        slot,
        kind,
        target,
        value,
    };
    let when = |slot, start_ms, duration_ms| FaultCtrl::Schedule {
        slot,
        start_ms,
        duration_ms,
    };
    let fault_frames: Vec<Vec<Frame>> = (0..3_000u64)
        .map(|i| {
            match i {
                200 => vec![
                    set(0, FaultKind::Drop, id("Airbag_01"), 0.0),
                    when(0, 300, 200),
                    set(1, FaultKind::PeriodScale, id("Motor_03"), 0.5),
                    when(1, 600, 300),
                ],
                1000 => vec![
                    set(2, FaultKind::ChecksumRandom, id("ESP_05"), 0.0),
                    FaultCtrl::ScheduleCounted {
                        slot: 2,
                        start_ms: 1000,
                        duration_ms: 500,
                        count: 5,
                    },
                    set(3, FaultKind::ChecksumOffset, id("ESP_05"), 9.0),
                    when(3, 1600, 200),
                    set(4, FaultKind::CounterFrozen, id("Airbag_01"), 0.0),
                    when(4, 1600, 200),
                    set(5, FaultKind::WrongChecksum, id("Klemmen_Status_01"), 0.0),
                    when(5, 2000, 0),
                ],
                2500 => vec![FaultCtrl::Clear { slot: 5 }],
                _ => vec![],
            }
            .iter()
            .map(FaultCtrl::encode)
            .collect()
        })
        .collect();
    let esp05 = profile.sent_message(k("ESP_05")).unwrap();
    let p = esp05.protected.copied().unwrap();
    let mut bad_esp05 = 0u64;
    let mut frames = 0u64;
    let before = allocations();
    for i in 0..3_000u64 {
        for f in &fault_frames[i as usize] {
            plant.receive(f, i * 1_000_000);
        }
        plant.tick(i * 1_000_000, TickTiming::default(), &mut |f| {
            frames += 1;
            if f.can_id() == esp05.id {
                let c = p.counter.get_bits(f.data());
                bad_esp05 += u64::from(p.protection.verify(f.data(), c).is_err());
            }
        });
    }
    let during = allocations() - before;
    assert_eq!(
        during, 0,
        "{during} allocations in 3000 ticks with restbus faults"
    );
    assert_eq!(plant.counters().fault_ctrl.applied, 13);
    assert_eq!(plant.counters().fault_ctrl.invalid, 0);
    // ESP_05: the held checksum wrong in 14 of the 15 frames of [100, 400), the random one in
    // its 5 counted frames, the offset in the 10 frames of [1600, 1800).
    assert_eq!(bad_esp05, 14 + 5 + 10);
    assert!(frames > 0);
}
