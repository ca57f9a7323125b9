//! The plant's tick logic with injected time: publish schedule, command application, timeout
//! and recovery, bad input, and lockstep determinism.

mod common;

use common::bus::{Bus, Roll, Status};
use rollplant::bus::FaultBits;
use rollplant::can::Frame;
use rollplant::model::{BarMode, Vehicle, VehicleParams};
use rollplant::plant::{
    OverrunSetting, Plant, PlantMode, PlantSettings, SteerFallback, TickTiming, run_command,
};

const MS: u64 = 1_000_000;

fn settings(fallback: SteerFallback) -> PlantSettings {
    PlantSettings {
        dt: 1e-3,
        speed: 60.0 / 3.6,
        bar_mode: BarMode::Passive,
        hold_speed: true,
        steer_fallback: fallback,
        overrun: OverrunSetting::Skip,
    }
}

fn plant(fallback: SteerFallback) -> Plant {
    Plant::new(
        Vehicle::new(VehicleParams::paper()),
        Bus::new().profile,
        settings(fallback),
    )
}

struct Ecu {
    bus: Bus,
    counter: u64,
}

impl Ecu {
    fn new() -> Self {
        Self {
            bus: Bus::new(),
            counter: 0,
        }
    }
    fn steer(&mut self, deg: f64) -> Frame {
        self.counter += 1;
        self.bus.steer(deg, self.counter)
    }
}

/// Runs `ticks` ticks from `start`, feeding `input(tick)` frames first; returns every frame sent.
fn run(
    p: &mut Plant,
    start: u64,
    ticks: u64,
    mut input: impl FnMut(u64) -> Vec<Frame>,
) -> Vec<(u64, Frame)> {
    let mut sent = Vec::new();
    for k in start..start + ticks {
        for f in input(k) {
            p.receive(&f, k * MS);
        }
        p.tick(k * MS, TickTiming::default(), &mut |f| sent.push((k, *f)));
    }
    sent
}

fn statuses(bus: &Bus, sent: &[(u64, Frame)]) -> Vec<(u64, Status)> {
    sent.iter()
        .filter_map(|(k, f)| bus.status(f).map(|s| (*k, s)))
        .collect()
}

#[test]
fn publishes_each_message_at_its_dbc_period() {
    let mut p = plant(SteerFallback::HoldLast);
    let mut ecu = Ecu::new();
    run(&mut p, 0, 1000, |_| vec![ecu.steer(0.0)]);
    let counters = p.counters();
    let sent: Vec<(&str, u64)> = counters
        .sent
        .iter()
        .map(|(n, c)| (n.as_str(), *c))
        .collect();
    assert_eq!(
        sent,
        [
            ("ROLL_STATE", 1000),
            ("WHEEL_LOADS", 500),
            ("MOTION", 100),
            ("POSITION", 100),
            ("BAR_STATE", 100),
            ("PLANT_STATUS", 10),
            ("PLANT_HEALTH", 10),
        ]
    );
}

#[test]
fn steering_commands_drive_the_model_and_roll_state_reports_it() {
    let mut p = plant(SteerFallback::HoldLast);
    let mut ecu = Ecu::new();
    let bus = Bus::new();
    let sent = run(&mut p, 0, 2000, |_| vec![ecu.steer(2.0)]);
    assert!((p.inputs().road_wheel_angle - 2f64.to_radians()).abs() < 1e-6);
    let rolls: Vec<Roll> = sent.iter().filter_map(|(_, f)| bus.roll(f)).collect();
    assert_eq!(rolls.len(), 2000);
    assert!(rolls.last().unwrap().angle_deg > 2.0);
    // The plant's own ROLL_STATE counter steps by one, mod 16.
    for w in rolls.windows(2) {
        assert_eq!(w[1].counter, (w[0].counter + 1) % 16);
    }
    let status = statuses(&bus, &sent);
    assert!(
        status
            .iter()
            .all(|(_, s)| s.faults.is_empty() && s.mode == PlantMode::Running),
        "{status:?}"
    );
}

#[test]
fn a_steering_timeout_raises_the_fault_ramps_to_zero_and_recovers_cleanly() {
    let mut p = plant(SteerFallback::RampToZero {
        rate: 10f64.to_radians(),
    });
    let mut ecu = Ecu::new();
    let bus = Bus::new();
    run(&mut p, 0, 500, |_| vec![ecu.steer(3.0)]);
    // The ECU goes quiet: the timeout comes 50 ms after the last frame (tick 499), then the angle
    // ramps from 3 deg at 10 deg/s.
    let mut quiet = run(&mut p, 500, 200, |_| vec![]);
    let angle = p.inputs().road_wheel_angle.to_degrees();
    assert!((angle - (3.0 - 10.0 * 0.149)).abs() < 0.02, "{angle}");
    quiet.extend(run(&mut p, 700, 200, |_| vec![]));
    assert_eq!(p.inputs().road_wheel_angle, 0.0);
    let faulted: Vec<u64> = statuses(&bus, &quiet)
        .iter()
        .filter(|(_, s)| s.faults.contains(FaultBits::COMMAND_TIMEOUT))
        .map(|(k, _)| *k)
        .collect();
    assert_eq!(
        faulted,
        [600, 700, 800],
        "timeout raised in every status window after 50 ms"
    );
    // Commands resume: applied at once, fault gone after the next full window.
    let resumed = run(&mut p, 900, 300, |_| vec![ecu.steer(1.0)]);
    assert!((p.inputs().road_wheel_angle - 1f64.to_radians()).abs() < 1e-6);
    let faults: Vec<(u64, bool)> = statuses(&bus, &resumed)
        .iter()
        .map(|(k, s)| (*k, s.faults.contains(FaultBits::COMMAND_TIMEOUT)))
        .collect();
    assert_eq!(faults, [(900, true), (1000, false), (1100, false)]);
    assert_eq!(
        p.counters().rx.timeouts(0),
        1,
        "STEER_CMD is input message 0"
    );
}

#[test]
fn hold_last_keeps_the_angle_through_a_timeout() {
    let mut p = plant(SteerFallback::HoldLast);
    let mut ecu = Ecu::new();
    run(&mut p, 0, 100, |_| vec![ecu.steer(2.5)]);
    run(&mut p, 100, 300, |_| vec![]);
    assert!((p.inputs().road_wheel_angle - 2.5f64.to_radians()).abs() < 1e-6);
}

#[test]
fn bad_frames_are_counted_raised_and_change_nothing() {
    let mut p = plant(SteerFallback::HoldLast);
    let mut ecu = Ecu::new();
    let bus = Bus::new();
    run(&mut p, 0, 100, |_| vec![ecu.steer(1.0)]);
    let good_counter = ecu.counter;
    let encoded = ecu.steer(5.0);
    let mut bytes = [0u8; 8];
    bytes.copy_from_slice(encoded.data());
    bytes[7] ^= 0xFF;
    let bad_crc = Frame::new(encoded.id(), &bytes).unwrap();
    ecu.counter = good_counter; // the rejected frame did not count
    let too_far = ecu.steer(90.0);
    let short = Frame::new(0x100, &[1, 2, 3]).unwrap();
    let unknown = Frame::new(0x7FF, &[0; 8]).unwrap();
    let frames = [bad_crc, too_far, short, unknown];
    // Right after the good stream: a 4-bit counter that steps on after a silence longer than
    // 15 periods would be a CounterJump, whatever else is wrong with the frame.
    let sent = run(&mut p, 100, 101, |k| {
        if k == 101 { frames.to_vec() } else { vec![] }
    });
    assert!(
        (p.inputs().road_wheel_angle - 1f64.to_radians()).abs() < 1e-6,
        "nothing bad was applied"
    );
    let (tick, status) = *statuses(&bus, &sent).last().unwrap();
    assert_eq!(tick, 200, "the first status after the bad frames");
    for f in [
        FaultBits::BAD_CHECKSUM,
        FaultBits::OUT_OF_RANGE,
        FaultBits::BAD_DLC,
        FaultBits::UNKNOWN_ID,
    ] {
        assert!(status.faults.contains(f), "{:?} lacks {f:?}", status.faults);
    }
    assert_eq!(p.counters().rx.rejected_total(), 4);
}

#[test]
fn plant_ctrl_pauses_resets_and_switches_the_bar() {
    let mut p = plant(SteerFallback::HoldLast);
    let mut ecu = Ecu::new();
    let bus = Bus::new();
    run(&mut p, 0, 300, |_| vec![ecu.steer(2.0)]);
    let ctrl = |run, bar| bus.ctrl(run, 60.0, bar);
    run(&mut p, 300, 1, |_| {
        vec![ctrl(run_command::PAUSE, 2.0), ecu.steer(2.0)]
    });
    let frozen = *p.state();
    run(&mut p, 301, 100, |_| vec![ecu.steer(2.0)]);
    assert_eq!(p.state(), &frozen, "paused: the model does not step");
    assert_eq!(p.inputs().bar_mode, BarMode::Active);
    let abar = bus.abar(-500.0, -400.0, 1);
    run(&mut p, 401, 1, |_| {
        vec![abar, ctrl(run_command::RESET, 1.0), ecu.steer(2.0)]
    });
    assert_eq!(p.state().roll, 0.0);
    assert_eq!(
        p.inputs().bar_torque_cmd,
        [0.0; 2],
        "a reset clears the bar command"
    );
    run(&mut p, 402, 1, |_| {
        vec![ctrl(run_command::RUN, 1.0), ecu.steer(2.0)]
    });
    run(&mut p, 403, 100, |_| vec![ecu.steer(2.0)]);
    assert!(p.state().roll > 0.0);
}

#[test]
fn the_same_frames_by_tick_give_bit_identical_outputs() {
    let once = || {
        let mut p = plant(SteerFallback::HoldLast);
        let mut ecu = Ecu::new();
        let rule = rollplant::maneuver::named("paper-fig5").unwrap();
        run(&mut p, 0, 3000, |k| {
            vec![ecu.steer(rule.angle_at(k as f64 * 1e-3).to_degrees())]
        })
    };
    assert_eq!(once(), once());
}

/// A campaign's in-process plant (`stop_at_pause`) ends its loop at the tick it reads the Pause
/// that ends the case, so the driver winding down after its last command (its thread ending, a
/// loaded machine descheduling it) costs no STEER_CMD timeout; a plant that runs on after the
/// Pause counts one once the steering has been silent for its 50 ms.
#[test]
fn a_campaign_plant_stops_at_the_pause_that_ends_its_case() {
    use rollplant::can::transport::{IdFilter, Transport, VirtualBus};
    use rollplant::plant::{LogRecord, PlantOnBus, command_filter};
    use rollplant::rt::{LogSink, LoopConfig, TickHandler, TickInfo, lockstep_runner};
    use std::sync::atomic::AtomicBool;

    const PAUSE_AT: u64 = 200;
    let run = |stop_at_pause: bool| {
        let channel = format!("stop-at-pause-{}-{stop_at_pause}", std::process::id());
        let bus = Bus::new();
        let p = plant(SteerFallback::HoldLast);
        let plant_end = VirtualBus::open(Some(&channel), &command_filter(&bus.profile));
        let mut driver = VirtualBus::open(Some(&channel), &IdFilter::only(&[]));
        let mut on_bus = PlantOnBus::timed_at_read(p, Box::new(plant_end));
        on_bus.stop_at_pause = stop_at_pause;
        let mut ecu = Ecu::new();
        let mut runner = lockstep_runner(&LoopConfig {
            releases: Some(1000),
            period_ns: MS,
            ..LoopConfig::default()
        })
        .unwrap();
        let mut handler = |t: &TickInfo, log: &mut LogSink<LogRecord>| {
            // The driver: RUN, steering every tick, and the Pause that ends the case; then
            // nothing (it winds down).
            if t.release == 0 {
                driver.send(&bus.ctrl(run_command::RUN, 60.0, 1.0)).unwrap();
            }
            if t.release < PAUSE_AT {
                driver.send(&ecu.steer(1.0)).unwrap();
            } else if t.release == PAUSE_AT {
                driver
                    .send(&bus.ctrl(run_command::PAUSE, 60.0, 1.0))
                    .unwrap();
            }
            on_bus.tick(t, log)
        };
        runner.run(&mut handler, &mut LogSink::none(), &AtomicBool::new(false));
        let steer = bus
            .profile
            .input_message(rollplant::bus::quantity::Input::RoadWheelAngle);
        (
            runner.into_stats().ticks,
            on_bus.plant.counters().rx.timeouts(steer.unwrap()),
        )
    };
    assert_eq!(run(true), (PAUSE_AT + 1, 0), "(ticks, STEER_CMD timeouts)");
    let (ticks, timeouts) = run(false);
    assert_eq!((ticks, timeouts), (1000, 1), "without stop_at_pause");
}
