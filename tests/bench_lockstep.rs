//! The plant and the ECU in lockstep over the in-process virtual bus (one thread, ticks back to
//! back on a manual clock, the ECU first in each tick so that the plant reads each command in the
//! tick it was sent): the ECU's decoded run matches `simulate` sample by sample, and the ECU's
//! tick path does not allocate.

use std::sync::atomic::AtomicBool;

use rollplant::bus::BusProfile;
use rollplant::can::transport::VirtualBus;
use rollplant::commands::ecu::{PlayArgs, plan_from};
use rollplant::config::plant_from;
use rollplant::ecu::{Controller, EcuOnBus};
use rollplant::maneuver::SteeringRule;
use rollplant::model::{BarMode, Vehicle, VehicleParams};
use rollplant::plant::{PlantOnBus, command_filter};
use rollplant::rt::{Flow, LogSink, LoopConfig, TickHandler, TickInfo, lockstep_runner};
use rollplant::sim::{Sample, SimSettings, simulate};
use std::sync::Arc;

mod common;
use common::alloc_count;

#[global_allocator]
static ALLOC: alloc_count::Counting = alloc_count::Counting;

const DURATION: f64 = 3.0;

fn play(controller: Controller) -> PlayArgs {
    PlayArgs {
        bar: None,
        controller,
        ecu_config: None,
        duration: Some(DURATION),
        connect_timeout: 5.0,
        record: None,
        json: false,
    }
}

struct Lockstep {
    samples: Vec<Sample>,
    /// The ECU's allocations over every tick after the first 500 (the listening and reset
    /// phases, then the run).
    allocations: u64,
    expected_samples: u64,
    lost: u64,
    abar_sent: u64,
    timed: u64,
    lag: Option<(i64, i64)>,
}

fn lockstep(rule: &str, controller: Controller) -> Lockstep {
    lockstep_on(Arc::new(BusProfile::embedded().unwrap()), rule, controller)
}

fn lockstep_on(profile: Arc<BusProfile>, rule: &str, controller: Controller) -> Lockstep {
    let (plan, case) = plan_from(rule, Some(75.0), &play(controller)).unwrap();
    let channel = format!(
        "lockstep-{}-{rule}-{controller:?}-{}",
        std::process::id(),
        profile.file()
    );
    let plant = plant_from(
        Arc::clone(&profile),
        None,
        None,
        None,
        Some(75.0),
        Some(case.bar),
    )
    .unwrap();
    let plant_bus = VirtualBus::open(Some(&channel), &command_filter(&profile));
    let mut plant = PlantOnBus::timed_at_read(plant, Box::new(plant_bus));
    let ecu_bus = VirtualBus::open(Some(&channel), &EcuOnBus::filter(&profile));
    let mut ecu = Some(EcuOnBus::new(plan, profile, Box::new(ecu_bus)).unwrap());
    // The ECU ticks at its steering message's period: every `every` plant ticks.
    let every = (ecu.as_ref().unwrap().tick_s() / 1e-3).round() as u64;
    let (mut plant_log, mut ecu_log) = (LogSink::none(), LogSink::none());
    let mut allocations = 0;
    let mut runner = lockstep_runner(&LoopConfig {
        releases: Some(20_000),
        ..LoopConfig::default()
    })
    .unwrap();
    let mut handler = |t: &TickInfo, _: &mut LogSink<()>| {
        let e = ecu.as_mut().unwrap();
        let mut flow = Flow::Continue;
        if t.index.is_multiple_of(every) {
            let ecu_tick = TickInfo {
                index: t.index / every,
                release: t.release / every,
                period_ns: t.period_ns * every,
                ..*t
            };
            let n = alloc_count::allocations_in(|| {
                flow = e.tick(&ecu_tick, &mut ecu_log);
            });
            if t.index >= 500 {
                allocations += n;
            }
        }
        plant.tick(t, &mut plant_log);
        flow
    };
    runner.run(&mut handler, &mut LogSink::none(), &AtomicBool::new(false));
    let ecu = ecu.take().unwrap();
    assert!(ecu.error().is_none(), "{:?}", ecu.error());
    assert!(ecu.is_complete(), "the run reached its duration");
    Lockstep {
        allocations,
        expected_samples: ecu.expected_samples(),
        lost: ecu.lost_roll_frames(),
        abar_sent: ecu.counters().sent.get(1).copied().unwrap_or(0),
        timed: ecu.latency().timed(),
        lag: ecu.steer_lag_ticks(),
        samples: ecu.into_samples(),
    }
}

fn offline(rule: &SteeringRule) -> Vec<Sample> {
    let s = SimSettings {
        speed: 75.0 / 3.6,
        bar_mode: BarMode::Passive,
        hold_speed: true,
        dt: 1e-3,
        duration: DURATION,
    };
    simulate(&Vehicle::new(VehicleParams::paper()), rule, &s)
        .unwrap()
        .0
}

/// The rule with its angle sampled every 1 ms and rounded to STEER_CMD's 0.001 deg steps: what
/// the plant applies when the ECU plays `rule` in lockstep.
fn quantised(rule: &SteeringRule) -> SteeringRule {
    let mut csv = String::from("time_s,road_wheel_angle_deg\n");
    for k in 0..=(DURATION * 1e3) as u64 {
        let deg = rule.angle_at(k as f64 * 1e-3).to_degrees();
        // As the codec rounds: to the nearest step, ties to even.
        let raw = (deg / 0.001).round_ties_even();
        csv += &format!("{},{}\n", k as f64 * 1e-3, raw * 0.001);
    }
    SteeringRule::parse("quantised", &csv).unwrap()
}

#[test]
fn in_lockstep_the_ecu_sees_the_simulated_run_within_half_a_signal_step() {
    let run = lockstep("paper-fig5", Controller::None);
    let samples = run.samples;
    assert_eq!(samples.len() as u64, run.expected_samples);
    assert_eq!(run.lost, 0);
    assert_eq!(
        run.lag,
        Some((0, 0)),
        "each command applied in the tick it was sent"
    );
    let rule = SteeringRule::load("paper-fig5").unwrap();
    // The plant applies the steering at 0.001 deg resolution; against a simulation with that
    // same steering the decoded values may differ only by the output signals' rounding: half a
    // step of RollAngle (0.005 deg), RollRate (0.01 deg/s), LateralAccel (0.001 m/s2) and
    // WheelLoad (0.5 N).
    // The ECU's sample k is the frame of the run's k-th plant tick: the state after its step,
    // simulate's sample k + 1 (sample 0 is the state before the first step, never published).
    let exact = offline(&quantised(&rule));
    assert_eq!(exact.len(), samples.len() + 1);
    let exact = &exact[1..];
    let mut worst_roll = 0.0f64;
    for (k, (b, o)) in samples.iter().zip(exact).enumerate() {
        assert!((b.time - o.time).abs() < 1e-9, "sample {k} at {} s", b.time);
        let droll = (b.out.roll - o.out.roll).abs().to_degrees();
        assert!(
            droll <= 0.0025 + 1e-9,
            "sample {k}: roll differs by {droll} deg"
        );
        let drate = (b.out.roll_rate - o.out.roll_rate).abs().to_degrees();
        assert!(
            drate <= 0.005 + 1e-9,
            "sample {k}: roll rate differs by {drate} deg/s"
        );
        let day = (b.out.lateral_accel - o.out.lateral_accel).abs();
        assert!(
            day <= 0.0005 + 1e-9,
            "sample {k}: lateral accel differs by {day}"
        );
        worst_roll = worst_roll.max(droll);
    }
    // WHEEL_LOADS comes every 2 ms, so every other sample holds the previous tick's loads; which
    // ones depends on the parity of the plant's tick when the run started. One of the two
    // parities must fit every sample.
    let load_error = |parity: usize| {
        let mut worst = 0.0f64;
        for (k, b) in samples.iter().enumerate() {
            let held = if k % 2 == parity || k == 0 {
                &exact[k]
            } else {
                &exact[k - 1]
            };
            for w in 0..4 {
                worst = worst.max((b.out.wheel_load[w] - held.out.wheel_load[w]).abs());
            }
        }
        worst
    };
    let worst_load = load_error(0).min(load_error(1));
    assert!(
        worst_load <= 0.25 + 1e-9,
        "wheel loads differ by {worst_load} N"
    );
    // Against the rule itself, the steering's rounding adds its own small error.
    let nominal = offline(&rule);
    let dq = exact
        .iter()
        .zip(&nominal[1..])
        .map(|(a, b)| (a.out.roll - b.out.roll).abs().to_degrees())
        .fold(0.0, f64::max);
    println!(
        "lockstep: {} samples; worst roll {worst_roll:.5} deg, worst wheel load {worst_load:.3} N; \
         0.001 deg steering resolution moves the roll by at most {dq:.6} deg",
        samples.len()
    );
    assert!(
        dq < 1e-4,
        "the steering resolution matters little: {dq} deg"
    );
}

#[test]
fn the_ecu_tick_path_does_not_allocate() {
    let run = lockstep("paper-fig5", Controller::Pid);
    assert!(run.abar_sent > 500, "ABAR_CMD sent: {}", run.abar_sent);
    assert!(run.timed > 2_000, "round trips timed: {}", run.timed);
    assert_eq!(run.allocations, 0, "the ECU allocated during its ticks");
}

/// On a vehicle's own database (no plant control, no counter echo, 10 ms steering) the ECU
/// starts the run from the plant's running state and rebuilds it from the ESP frames: the max
/// roll agrees with `simulate` within what the 10 ms steering hold can move it (0.05 deg) plus
/// half the stand-in's 0.01 deg step.
#[test]
fn in_lockstep_on_the_hyundai_database() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("hil-config/bus/hyundai-2015-ccan.toml");
    let profile = Arc::new(BusProfile::load(Some(&path)).unwrap());
    let run = lockstep_on(profile, "paper-fig5", Controller::None);
    assert_eq!(run.samples.len() as u64, run.expected_samples);
    assert_eq!(run.lost, 0);
    assert_eq!(run.allocations, 0);
    let rule = SteeringRule::load("paper-fig5").unwrap();
    let offline = rollplant::sim::Summary::of(&offline(&rule));
    let ours = rollplant::sim::Summary::of(&run.samples);
    println!(
        "hyundai: max roll {:.3} deg (simulate {:.3}), max lateral accel {:.3} (simulate {:.3})",
        ours.max_roll_deg,
        offline.max_roll_deg,
        ours.max_lateral_accel_mps2,
        offline.max_lateral_accel_mps2
    );
    assert!((ours.max_roll_deg - offline.max_roll_deg).abs() <= 0.055);
    assert!(
        (ours.max_lateral_accel_mps2 - offline.max_lateral_accel_mps2).abs()
            <= 0.02 * offline.max_lateral_accel_mps2 + 0.005
    );
}
