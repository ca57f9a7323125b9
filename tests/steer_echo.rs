//! What a ROLL_STATE "reflects": its `SteerCounterEcho` names the last STEER_CMD the plant had
//! accepted when it computed the frame, and that frame is the first whose content depends on the
//! command: the frame carries the state after the step that applied it, so LateralAccel and
//! RollRate move in it at once, and RollAngle as soon as the roll exceeds its 0.005 deg
//! resolution. The bench's round-trip latency rests on this definition (src/ecu/latency.rs).

mod common;

use common::bus::{Bus, Roll};
use rollplant::can::Frame;
use rollplant::model::{BarMode, Vehicle, VehicleParams};
use rollplant::plant::{
    NO_STEER_YET, OverrunSetting, Plant, PlantSettings, SteerFallback, TickTiming,
};

const MS: u64 = 1_000_000;

fn plant() -> Plant {
    Plant::new(
        Vehicle::new(VehicleParams::paper()),
        Bus::new().profile,
        PlantSettings {
            dt: 1e-3,
            speed: 75.0 / 3.6,
            bar_mode: BarMode::Passive,
            hold_speed: true,
            steer_fallback: SteerFallback::HoldLast,
            overrun: OverrunSetting::Skip,
        },
    )
}

/// Runs 40 ticks with a STEER_CMD each tick: 0 deg, except `step_deg` from tick `step_at` on
/// (when given). Returns each tick's ROLL_STATE.
fn roll_states(step: Option<(u64, f64)>) -> Vec<Roll> {
    let bus = Bus::new();
    let mut p = plant();
    // The frame that proves the counter alive (held; counter 15, before 0).
    p.receive(&bus.steer(0.0, 15), 0);
    let mut out = Vec::new();
    for k in 0..40u64 {
        let counter = k % 16;
        let deg = match step {
            Some((at, deg)) if k >= at => deg,
            _ => 0.0,
        };
        let cmd = bus.steer(deg, counter);
        p.receive(&cmd, k * MS);
        let mut sent: Vec<Frame> = Vec::new();
        p.tick(k * MS, TickTiming::default(), &mut |f| sent.push(*f));
        let roll = sent
            .iter()
            .find_map(|f| bus.roll(f))
            .expect("ROLL_STATE every tick");
        out.push(roll);
    }
    out
}

#[test]
fn the_frame_that_echoes_a_command_is_the_first_to_depend_on_it() {
    const AT: u64 = 20;
    let base = roll_states(None);
    let stepped = roll_states(Some((AT, 3.0)));
    for (k, (a, b)) in base.iter().zip(&stepped).enumerate() {
        // Tick k read the k-th command (counters 0, 1, 2, ...) before stepping.
        assert_eq!(b.echo, k as u8 % 16, "tick {k}");
        if (k as u64) < AT {
            assert_eq!(a, b, "tick {k}: before the step the frames are identical");
        }
    }
    let (a, b) = (&base[AT as usize], &stepped[AT as usize]);
    assert!(
        (b.lateral_accel - a.lateral_accel).abs() > 0.1,
        "the echoing frame's LateralAccel moves at once: {} -> {}",
        a.lateral_accel,
        b.lateral_accel
    );
    // The frame is the state after the tick's step: the roll has started to move in it, but by
    // less than the 0.005 deg RollAngle resolution; RollRate (0.01 deg/s) shows it at once.
    assert!(
        (b.rate_dps - a.rate_dps).abs() >= 0.01,
        "the echoing frame's RollRate moves at once: {} -> {}",
        a.rate_dps,
        b.rate_dps
    );
    let angle_from = (AT as usize..40)
        .find(|&k| stepped[k].angle_deg != base[k].angle_deg)
        .expect("the roll angle follows");
    println!(
        "STEER_CMD step at tick {AT}: LateralAccel and RollRate changed in tick {AT}, RollAngle (0.005 deg steps) in tick {angle_from}"
    );
}

#[test]
fn before_any_command_the_echo_is_the_value_before_zero() {
    let bus = Bus::new();
    let mut p = plant();
    let mut sent = Vec::new();
    p.tick(0, TickTiming::default(), &mut |f| sent.push(*f));
    let roll = sent.iter().find_map(|f| bus.roll(f)).unwrap();
    assert_eq!(roll.echo, NO_STEER_YET);
    assert_eq!((NO_STEER_YET + 1) % 16, 0);
}
