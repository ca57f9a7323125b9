//! `rollplant bench` in real time on the in-process virtual bus: the plant loop and the ECU loop
//! on their own threads, as the README's main command runs them.
//! - The bench's max roll and minimum wheel load agree with `simulate` within the CAN signals'
//!   resolution plus one tick of delay (more when a skipped release made the delay uneven).
//! - The active-bar PID lowers the max roll against the passive bar alone.
//! - Every STEER_CMD's round trip is accounted for.
//! - On a vehicle's own bus, no fault, and only what the bus carries is measured.
//!
//! - Every frame the plant rejected is explained by a stall of the ECU loop measured in the run.
//!
//! Runs take turns (one lock, and nextest's `realtime` group across processes): two benches at
//! once would share the two CPUs.

mod common;

use rollplant::commands::bench::{BenchArgs, BenchReport, run_bench};
use rollplant::maneuver::SteeringRule;
use rollplant::model::{BarMode, Vehicle, VehicleParams};
use rollplant::sim::{SimSettings, simulate};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex, OnceLock};

/// 3 s of paper-fig5 hold its max roll (2.17 s) and its minimum wheel load (2.13 s).
const DURATION: &str = "3";

fn bench(controller: &str) -> BenchReport {
    bench_on(controller, &[])
}

fn bench_on(controller: &str, more: &[&str]) -> BenchReport {
    static TURN: Mutex<()> = Mutex::new(());
    let _turn = TURN.lock().unwrap_or_else(|p| p.into_inner());
    let channel = format!("bench-test-{}-{controller}", std::process::id());
    let mut args = vec![
        "bench",
        "--interface",
        "virtual",
        "--channel",
        &channel,
        "--duration",
        DURATION,
        "--controller",
        controller,
    ];
    args.extend(more);
    let args = common::args_of::<BenchArgs>(args);
    let report = run_bench(&args, Arc::new(AtomicBool::new(false)), |s| {
        eprintln!("{s}")
    })
    .unwrap();
    println!("{}", report.text());
    assert!(report.ecu.complete, "the run reached its duration");
    assert_eq!(report.ecu.bad_frames, 0);
    common::explain::assert_bench_consequences_explained(&report);
    report
}

fn passive() -> &'static BenchReport {
    static RUN: OnceLock<BenchReport> = OnceLock::new();
    RUN.get_or_init(|| bench("none"))
}

#[test]
fn max_roll_and_min_wheel_load_agree_with_simulate() {
    let r = passive();
    let s = r.ecu.summary.as_ref().expect("samples");
    let rule = SteeringRule::load("paper-fig5").unwrap();
    let sim = SimSettings {
        speed: 75.0 / 3.6,
        bar_mode: BarMode::Passive,
        hold_speed: true,
        dt: 1e-3,
        duration: 3.0,
    };
    let (samples, _) = simulate(&Vehicle::new(VehicleParams::paper()), &rule, &sim).unwrap();
    let o = rollplant::sim::Summary::of(&samples);
    // One tick of delay moves a sampled signal by at most its largest change in one tick.
    let step = |f: &dyn Fn(&rollplant::sim::Sample) -> f64| {
        samples
            .windows(2)
            .map(|w| (f(&w[1]) - f(&w[0])).abs())
            .fold(0.0, f64::max)
    };
    let roll_tick = step(&|s| s.out.roll.to_degrees());
    let load_tick = (0..4)
        .map(|w| step(&|s| s.out.wheel_load[w]))
        .fold(0.0, f64::max);
    // The bench reports, per sample, how many ticks the applied steering lagged the rule. A
    // uniform lag only shifts the run in time, which leaves its max and min as they are; what
    // changes them is an uneven lag, by at most its spread in ticks. With the phase-locked bench
    // the spread is at most 2 ticks (a send that falls now just before, now just after the
    // plant's release, and the echo's tick) plus what the loops' own stalls explain: releases the
    // ECU skipped, and the plant's largest lag behind wall time (its catch-up runs steps back to
    // back under one command). A spread the loops do not account for fails.
    let (lo, hi) = r.ecu.steer_lag_ticks.expect("samples");
    let explained = 2
        + r.ecu.ecu_loop.skipped_releases as i64
        + (r.plant.timing.max_model_lag_s * 1e3).ceil() as i64;
    assert!(
        hi - lo <= explained,
        "steering lag {lo} to {hi} ticks: more than the {explained} ticks the loops' stalls explain"
    );
    let ticks = explained as f64;
    // Resolution: half a step of RollAngle (0.005 deg) and of WheelLoad (0.5 N). WHEEL_LOADS
    // comes every 2 ms, so the bench sees every other tick's loads: one more tick there.
    let roll_tol = 0.0025 + ticks * roll_tick;
    let load_tol = 0.25 + (ticks + 1.0) * load_tick;
    let droll = (s.max_roll_deg - o.max_roll_deg).abs();
    let dload = (s.min_wheel_load.load_n - o.min_wheel_load.load_n).abs();
    println!(
        "max roll: bench {:.4} deg, simulate {:.4} deg, |diff| {droll:.4} <= {roll_tol:.4} deg \
         (0.0025 + {ticks} x {roll_tick:.4} deg per tick)",
        s.max_roll_deg, o.max_roll_deg
    );
    println!(
        "min wheel load: bench {:.2} N, simulate {:.2} N, |diff| {dload:.2} <= {load_tol:.2} N \
         (0.25 + {} x {load_tick:.2} N per tick); steering lag {lo} to {hi} ticks, {} + {} releases skipped",
        s.min_wheel_load.load_n,
        o.min_wheel_load.load_n,
        ticks + 1.0,
        r.plant.timing.skipped_releases,
        r.ecu.ecu_loop.skipped_releases
    );
    assert!(droll <= roll_tol, "max roll differs by {droll} deg");
    assert!(dload <= load_tol, "min wheel load differs by {dload} N");
    assert_eq!(s.min_wheel_load.wheel, o.min_wheel_load.wheel);
}

#[test]
fn the_active_bar_pid_rolls_less_than_the_passive_bar() {
    let passive = passive();
    let pid = bench("pid");
    let (p, a) = (
        passive.ecu.summary.as_ref().unwrap(),
        pid.ecu.summary.as_ref().unwrap(),
    );
    println!("paper-fig5 at 75 km/h over the virtual bus, {DURATION} s:");
    println!("                     passive bar   active bar + PID");
    println!(
        "max |roll|           {:>8.3} deg   {:>8.3} deg",
        p.max_roll_deg, a.max_roll_deg
    );
    println!(
        "min wheel load       {:>8.1} N     {:>8.1} N",
        p.min_wheel_load.load_n, a.min_wheel_load.load_n
    );
    println!(
        "max |lateral accel|  {:>8.3} m/s2  {:>8.3} m/s2",
        p.max_lateral_accel_mps2, a.max_lateral_accel_mps2
    );
    assert!(pid.ecu.frames_sent[1].1 > 0, "the PID sent ABAR_CMD");
    assert!(
        a.max_roll_deg < p.max_roll_deg,
        "PID {} deg vs passive {} deg",
        a.max_roll_deg,
        p.max_roll_deg
    );
}

#[test]
fn an_ecu_with_no_plant_on_its_bus_says_so() {
    let channel = format!("bench-test-{}-empty", std::process::id());
    let args = common::args_of::<rollplant::commands::ecu::EcuArgs>([
        "ecu",
        "--interface",
        "virtual",
        "--channel",
        &channel,
        "--maneuver",
        "paper-fig5",
        "--connect-timeout",
        "0.2",
        "--no-fifo",
        "--no-mlock",
        "--no-affinity",
        "--no-dma-latency",
    ]);
    let e = rollplant::commands::ecu::run_ecu(&args, Arc::new(AtomicBool::new(false)), |_| {})
        .unwrap_err();
    let e = format!("{e:#}");
    assert!(
        e.contains("no plant on the bus") && e.contains("within 200 ms"),
        "{e}"
    );
    assert!(
        e.contains("`rollplant bench`"),
        "the in-process bus hint: {e}"
    );
}

#[test]
fn every_steering_round_trip_is_accounted_for() {
    let r = passive();
    let n = &r.ecu.latency_counts;
    let sent = r.ecu.frames_sent[0].1;
    assert_eq!(n.echoed + n.overtaken + n.unanswered + n.pending, sent);
    // (Unanswered ones only after a plant stall: checked with the rejections in `bench`.)
    assert!(
        n.pending <= 2,
        "at most the last tick's commands wait: {n:?}"
    );
    let l = &r.ecu.latency_us;
    assert!(0.0 < l.p50 && l.p50 <= l.p99 && l.p99 <= l.max, "{l:?}");
    println!(
        "round trip on the virtual bus: p50 {:.1} us, p99 {:.1} us, max {:.1} us \
         (target p99 <= 1200 us: one 1 ms period plus 200 us; not asserted, timing is the machine's)",
        l.p50, l.p99, l.max
    );
}

/// A vehicle's own bus (vw-mlb: no wheel loads, no position, no steering counter echo): the run
/// is normal, with no fault and no timeout that a stall measured in the run does not explain
/// (a pause of the ECU's sends, a re-anchoring of the plant's loop; the steering waits for its
/// first frame), and what the bus does not carry is named as not measured, never shown as a
/// value.
#[test]
fn a_vehicle_bus_runs_without_faults_and_shows_only_what_it_measured() {
    // `bench_on` asserted every CounterJump and timeout explained by a pause of the ECU's sends.
    let r = bench_on("none", &["--bus", "hil-config/bus/vw-mlb.toml"]);
    // Each fault the ECU saw, with what explains it: CounterJump and CommandTimeout a pause of
    // the ECU's sends (`bench_on` checked), RealTimeViolation a re-anchoring of the plant's loop
    // after a stall beyond its catch-up bound, RxOverflow frames the plant's receive queue lost;
    // each measured in this run.
    let t = &r.plant.timing;
    for f in r.ecu.plant_faults.split('|').filter(|f| *f != "none") {
        let explained = match f {
            "CounterJump" | "CommandTimeout" => true,
            "RealTimeViolation" => t.reanchors > 0,
            "RxOverflow" => r.plant.rx_drops > 0,
            _ => false,
        };
        assert!(
            explained,
            "{f} among the plant's faults ({}), unexplained: {} re-anchorings, {} receive drops",
            r.ecu.plant_faults, t.reanchors, r.plant.rx_drops
        );
    }
    let ecu = r.ecu.text();
    for unmeasured in [
        "min wheel load",
        "load transfer|",
        "final position",
        "round trip            p50",
    ] {
        assert!(!ecu.contains(unmeasured), "{unmeasured} shown:\n{ecu}");
    }
    for line in [
        "not measured          wheel loads, load transfer, position (not on this bus)",
        "steering lag          not measured (the bus carries no steering counter echo)",
        "round trip            not measured (the bus carries no steering counter echo)",
    ] {
        assert!(ecu.contains(line), "no `{line}`:\n{ecu}");
    }
}
