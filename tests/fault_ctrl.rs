//! FAULT_CTRL: faults set over the bus act like the same faults scheduled in-process, bit for
//! bit; a plant not started with `--allow-fault-injection` refuses and counts them; bad frames
//! are counted and change nothing; the actuator-lag fault slows the delivered bar torque.

mod common;

use common::bus::Bus;
use rollplant::bus::FaultBits;
use rollplant::bus::quantity::Output;
use rollplant::can::Frame;
use rollplant::model::{BarMode, Vehicle, VehicleParams};
use rollplant::plant::fault_ctrl::{FaultCtrl, fault_ctrl_id};
use rollplant::plant::inject::{Fault, FaultKind, Injector, Scheduled, SignalFault, TorqueFault};
use rollplant::plant::{
    OverrunSetting, Plant, PlantSettings, SteerFallback, TickTiming, faults_from_values,
    run_command,
};

const MS: u64 = 1_000_000;

fn plant(bar: BarMode) -> Plant {
    Plant::new(
        Vehicle::new(VehicleParams::paper()),
        Bus::new().profile,
        PlantSettings {
            dt: 1e-3,
            speed: 75.0 / 3.6,
            bar_mode: bar,
            hold_speed: true,
            steer_fallback: SteerFallback::HoldLast,
            overrun: OverrunSetting::Skip,
        },
    )
}

/// Runs 800 ticks of a steered plant (steering 2 deg from tick 0, ABAR_CMD of 600 N m front and
/// rear from tick 200 in active mode), feeding `extra(tick)` frames first; returns the frames.
fn run(p: &mut Plant, mut extra: impl FnMut(u64) -> Vec<Frame>) -> Vec<(u64, Frame)> {
    let bus = Bus::new();
    let mut sent = Vec::new();
    for k in 0..800u64 {
        for f in extra(k) {
            p.receive(&f, k * MS);
        }
        p.receive(&bus.steer(2.0, k), k * MS);
        if k.is_multiple_of(5) {
            let t = if k >= 200 { 600.0 } else { 0.0 };
            p.receive(&bus.abar(t, t, k / 5), k * MS);
        }
        p.tick(k * MS, TickTiming::default(), &mut |f| sent.push((k, *f)));
    }
    sent
}

/// RollAngle of the ROLL_STATE sent in tick `k`, deg.
fn roll_at(frames: &[(u64, Frame)], k: u64) -> f64 {
    let bus = Bus::new();
    frames
        .iter()
        .find_map(|(t, f)| (*t == k).then(|| bus.roll(f)).flatten())
        .unwrap()
        .angle_deg
}

fn over_the_bus(slot: usize, s: Scheduled) -> Vec<Frame> {
    let p = Bus::new().profile;
    FaultCtrl::for_scheduled(slot, &s, &p, 1e-3)
        .unwrap()
        .iter()
        .map(FaultCtrl::encode)
        .collect()
}

fn schedule() -> Vec<Scheduled> {
    let p = Bus::new().profile;
    let roll = p
        .outputs()
        .iter()
        .position(|m| m.name() == "ROLL_STATE")
        .unwrap();
    vec![
        Scheduled {
            fault: Fault::Signal(Output::RollAngle, SignalFault::Bias(2.0)),
            from_step: 100,
            to_step: 300,
        },
        Scheduled {
            fault: Fault::Signal(Output::LateralAccel, SignalFault::Noise(0.5)),
            from_step: 150,
            to_step: 400,
        },
        Scheduled {
            fault: Fault::Latency(15),
            from_step: 350,
            to_step: 450,
        },
        Scheduled {
            fault: Fault::WrongChecksum(roll),
            from_step: 500,
            to_step: 520,
        },
        Scheduled {
            fault: Fault::Torque(TorqueFault::Lag(0.2)),
            from_step: 200,
            to_step: 700,
        },
    ]
}

#[test]
fn faults_over_the_bus_are_the_faults_of_a_suite_bit_for_bit() {
    // In-process: the schedule given to the plant before the run (as `rollplant test` does).
    let mut local = plant(BarMode::Active);
    local.inject(Injector::new(schedule(), 0));
    let local_frames = run(&mut local, |_| vec![]);

    // Over the bus: the same faults in slots, sent before the first step.
    let mut remote = plant(BarMode::Active);
    remote.allow_fault_injection().unwrap();
    remote.inject(Injector::new(vec![], 0));
    let remote_frames = run(&mut remote, |k| {
        if k == 0 {
            schedule()
                .into_iter()
                .enumerate()
                .flat_map(|(slot, s)| over_the_bus(slot, s))
                .collect()
        } else {
            vec![]
        }
    });
    assert_eq!(remote.counters().fault_ctrl.applied, 10);
    assert_eq!(remote.counters().fault_ctrl.invalid, 0);
    assert_eq!(local_frames.len(), remote_frames.len());
    let differ = local_frames
        .iter()
        .zip(&remote_frames)
        .filter(|(a, b)| a != b)
        .count();
    assert_eq!(differ, 0, "{differ} frames differ");

    // And the faults did something: against a plant without faults, the roll reads 2 deg more
    // in the bias window, and InjectedFault is raised.
    let mut clean = plant(BarMode::Active);
    let clean_frames = run(&mut clean, |_| vec![]);
    let bus = Bus::new();
    let bias = roll_at(&remote_frames, 250) - roll_at(&clean_frames, 250);
    assert!((bias - 2.0).abs() < 0.1, "roll bias {bias} deg");
    let injected = remote_frames
        .iter()
        .filter_map(|(_, f)| bus.output(f))
        .any(|(_, v)| faults_from_values(&v).contains(FaultBits::INJECTED_FAULT));
    assert!(injected, "InjectedFault never raised");
}

#[test]
fn a_plant_not_allowed_refuses_and_counts_and_changes_nothing() {
    let mut refusing = plant(BarMode::Passive);
    let frames = run(&mut refusing, |k| {
        if k == 10 {
            over_the_bus(0, schedule()[0])
        } else {
            vec![]
        }
    });
    let c = refusing.counters().fault_ctrl;
    assert_eq!((c.applied, c.refused, c.invalid), (0, 2, 0));
    let mut clean = plant(BarMode::Passive);
    assert_eq!(frames, run(&mut clean, |_| vec![]));
}

#[test]
fn bad_fault_frames_are_counted_and_change_nothing() {
    let id = fault_ctrl_id();
    let roll = Output::RollAngle.index() as u16;
    let bad = vec![
        // Kind 99 is no fault.
        Frame::classic(id, &[0, 99, 0, 0, 0, 0, 0, 0]).unwrap(),
        // Four bytes instead of eight.
        Frame::classic(id, &[0, 1, 0, 2]).unwrap(),
        // Drop of a message the plant does not send (STEER_CMD is an input).
        FaultCtrl::Set {
            slot: 0,
            kind: FaultKind::Drop,
            target: 0x100,
            value: 0.0,
        }
        .encode(),
        // A latency longer than the plant keeps.
        FaultCtrl::Set {
            slot: 1,
            kind: FaultKind::Latency,
            target: 0,
            value: 900.0,
        }
        .encode(),
        // A noise sigma that is not a number.
        FaultCtrl::Set {
            slot: 2,
            kind: FaultKind::Noise,
            target: roll,
            value: f32::NAN,
        }
        .encode(),
        // Scheduling a slot with no fault set.
        FaultCtrl::Schedule {
            slot: 3,
            start_ms: 0,
            duration_ms: 100,
        }
        .encode(),
    ];
    let mut p = plant(BarMode::Passive);
    p.allow_fault_injection().unwrap();
    let n = bad.len() as u64;
    let frames = run(&mut p, |k| if k == 10 { bad.clone() } else { vec![] });
    let c = p.counters().fault_ctrl;
    assert_eq!((c.applied, c.invalid), (0, n));
    let mut clean = plant(BarMode::Passive);
    assert_eq!(frames, run(&mut clean, |_| vec![]));
}

#[test]
fn clearing_a_slot_ends_its_fault_now_and_a_reset_keeps_it() {
    let bus = Bus::new();
    let roll = Output::RollAngle.index() as u16;
    let mut p = plant(BarMode::Passive);
    p.allow_fault_injection().unwrap();
    let set = FaultCtrl::Set {
        slot: 6,
        kind: FaultKind::Stuck,
        target: roll,
        value: 7.5,
    }
    .encode();
    let forever = FaultCtrl::Schedule {
        slot: 6,
        start_ms: 0,
        duration_ms: 0,
    }
    .encode();
    let reset = bus.ctrl(run_command::RESET, 75.0, 1.0);
    let go = bus.ctrl(run_command::RUN, 75.0, 1.0);
    let frames = run(&mut p, |k| match k {
        5 => vec![set, forever],
        300 => vec![reset],
        301 => vec![go],
        600 => vec![FaultCtrl::Clear { slot: 6 }.encode()],
        _ => vec![],
    });
    assert!(roll_at(&frames, 4).abs() < 1.0, "before: the model's roll");
    assert_eq!(roll_at(&frames, 6), 7.5);
    assert_eq!(roll_at(&frames, 400), 7.5, "the fault outlives the reset");
    assert_eq!(roll_at(&frames, 599), 7.5);
    assert_ne!(roll_at(&frames, 601), 7.5, "cleared at 600");
    assert_eq!(p.counters().fault_ctrl.applied, 3);
}

/// The lag fault: the delivered torque (the model's bar torque state) follows a step of the
/// command with the fault's time constant, not the actuator's.
#[test]
fn the_actuator_lag_fault_slows_the_delivered_torque() {
    let tau_nominal = VehicleParams::paper().active_bar.time_constant_s;
    let bus = Bus::new();
    // Time from the command step until the delivered torque reaches 63 % of 600 N m.
    let rise = |schedule: Vec<Scheduled>| {
        let mut p = plant(BarMode::Active);
        p.inject(Injector::new(schedule, 0));
        for k in 0..800u64 {
            p.receive(&bus.steer(0.0, k), k * MS);
            if k.is_multiple_of(5) {
                let t = if k >= 200 { 600.0 } else { 0.0 };
                p.receive(&bus.abar(t, t, k / 5), k * MS);
            }
            p.tick(k * MS, TickTiming::default(), &mut |_| {});
            if k >= 200 && p.state().bar_torque[0] >= 0.632 * 600.0 {
                // The command read in tick 200 acts from the end of that tick's step.
                return (k + 1 - 200) as f64 * 1e-3;
            }
        }
        f64::INFINITY
    };
    let nominal = rise(vec![]);
    let slow = rise(vec![Scheduled {
        fault: Fault::Torque(TorqueFault::Lag(0.2)),
        from_step: 0,
        to_step: 800,
    }]);
    assert!(
        (nominal - tau_nominal).abs() <= 0.0015,
        "nominal rise {nominal} s, actuator tau {tau_nominal} s"
    );
    assert!(
        (slow - 0.2).abs() <= 0.0015,
        "rise under the fault {slow} s, not 0.2 s"
    );
}
