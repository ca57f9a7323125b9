//! Fresh outputs: what the plant publishes in a tick describes the state after that tick's step,
//! and equals `simulate`'s sample of the same instant bit for bit.

mod common;

use common::bus::Bus;
use rollplant::can::Frame;
use rollplant::maneuver::SteeringRule;
use rollplant::model::{BarMode, Vehicle, VehicleParams};
use rollplant::plant::{OverrunSetting, Plant, PlantSettings, SteerFallback, TickTiming};
use rollplant::sim::{SimSettings, simulate};

const MS: u64 = 1_000_000;
const TICKS: u64 = 600;
const STEP_AT: u64 = 100;
const STEER_DEG: f64 = 2.0;

#[test]
fn roll_state_in_lockstep_is_the_post_step_state_and_simulates_sample() {
    let vehicle = Vehicle::new(VehicleParams::paper());
    let speed = 75.0 / 3.6;
    // A steering step to 2 deg at tick 100: exactly representable on the bus (0.001 deg) and in
    // the rule (held after its last row).
    let rule = SteeringRule::parse(
        "step",
        &format!(
            "time_s,road_wheel_angle_deg\n0,0\n0.0995,0\n{},{STEER_DEG}\n",
            STEP_AT as f64 * 1e-3
        ),
    )
    .unwrap();
    let (samples, _) = simulate(
        &vehicle,
        &rule,
        &SimSettings {
            speed,
            bar_mode: BarMode::Passive,
            hold_speed: true,
            dt: 1e-3,
            duration: TICKS as f64 * 1e-3,
        },
    )
    .unwrap();
    assert_eq!(samples.len() as u64, TICKS + 1);

    let bus = Bus::new();
    let mut plant = Plant::new(
        vehicle.clone(),
        bus.profile.clone(),
        PlantSettings {
            dt: 1e-3,
            speed,
            bar_mode: BarMode::Passive,
            hold_speed: true,
            steer_fallback: SteerFallback::HoldLast,
            overrun: OverrunSetting::Skip,
        },
    );
    let mut moved = 0;
    for k in 0..TICKS {
        let deg = if k >= STEP_AT { STEER_DEG } else { 0.0 };
        plant.receive(&bus.steer(deg, k % 16), k * MS);
        assert_eq!(
            plant.state().roll.to_bits(),
            if k == 0 {
                0.0f64.to_bits()
            } else {
                samples[k as usize].out.roll.to_bits()
            },
            "tick {k} starts from the state simulate reached"
        );
        let mut sent: Vec<Frame> = Vec::new();
        let record = plant.tick(k * MS, TickTiming::default(), &mut |f| sent.push(*f));
        let sample = &samples[k as usize + 1];
        assert_eq!(record.model_time_s, sample.time, "tick {k}");
        assert_eq!(
            format!("{:?}", record.out),
            format!("{:?}", sample.out),
            "tick {k}: the published outputs are simulate's sample after the step"
        );
        assert_eq!(record.out, sample.out, "tick {k}");
        assert_eq!(
            record.out,
            vehicle.derivative(plant.state(), plant.inputs()).1,
            "tick {k}: the outputs of the state after the step"
        );
        let roll = sent
            .iter()
            .find_map(|f| bus.roll(f))
            .expect("ROLL_STATE every tick");
        // The frame carries the post-step roll, to its 0.005 deg resolution.
        let now = sample.out.roll.to_degrees();
        assert!(
            (roll.angle_deg - now).abs() <= 0.0025 + 1e-9,
            "tick {k}: RollAngle {} vs the post-step {now} deg",
            roll.angle_deg
        );
        let before = samples[k as usize].out.roll.to_degrees();
        if (now - before).abs() > 0.005 {
            moved += 1;
        }
    }
    assert!(
        moved > 10,
        "the roll moved by more than a step in {moved} ticks: the test tells before from after"
    );
}
