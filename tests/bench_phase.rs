//! The phase-locked bench: `rollplant bench` puts the ECU loop's releases half a period after the
//! plant's, so the steering round trip is the same in every run instead of depending on the
//! random phase of two free-running loops (before: p50 239 us in one run, 36 us in the next).
//!
//! In each of 5 runs the round-trip p50 lies between 0.4 and 0.7 of a period, and its p99 adds
//! nothing of its own beyond the wake-ups and the step in its path. A round trip is
//! `half a period + plant lateness - ECU lateness + plant step`: the ECU's wake-up shifts the
//! send, the plant's the read, and the ROLL_STATE goes out after the step. So its p99 may exceed
//! its p50 by at most two wake-up latencies (cyclictest's p99, the kernel's own loop at the
//! plant's priority and CPU, measured right before and right after that run, the larger of the
//! two: the machine is shared and its load changes from second to second) plus the plant's step
//! p99 of that run. (The issue asked for one wake-up latency: on a quiet machine, where
//! cyclictest's p99 is 24 us, the ECU's wake-up and the step's spread alone take 28 us.) The tail
//! must hold in most runs (3 of 5), not in every one: cyclictest runs between the bench runs, and
//! the machine is shared, so a burst of another tenant's load inside one 2 s run (seen in CI:
//! p50 + 211 us with cyclictest at 43 us before and 35 us after) is not the bench's.

use clap::Parser;
use rollplant::bench::{BenchArgs, run_bench};
use rollplant::rt::CpuPin;
use rollplant::tools::CyclictestSettings;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    bench: BenchArgs,
}

const PERIOD_US: f64 = 1000.0;
const RUNS: usize = 5;

/// cyclictest's p99 wake-up latency, us, at the plant loop's settings (SCHED_FIFO 80, the last
/// CPU, mlockall, cpu_dma_latency held), over 1.5 s.
fn cyclictest_p99_us() -> f64 {
    let settings = CyclictestSettings {
        program: "cyclictest".into(),
        interval_us: 1000,
        loops: 1500,
        fifo_priority: Some(80),
        cpu: CpuPin::Last.resolve(),
        lock_memory: true,
        hold_dma_latency: true,
        histogram_us: 10_000,
    };
    let run = settings.run().unwrap_or_else(|e| {
        panic!("cyclictest is needed for this comparison (scripts/rt-tests.sh installs it): {e}")
    });
    run.lateness.value_at_quantile(0.99) as f64 / 1e3
}

#[test]
fn round_trip_is_half_a_period_in_every_run() {
    let mut cyclictest = vec![cyclictest_p99_us()];
    let mut runs = Vec::new();
    for k in 0..RUNS {
        let channel = format!("bench-phase-{}-{k}", std::process::id());
        let args = Cli::parse_from([
            "bench",
            "--interface",
            "virtual",
            "--channel",
            &channel,
            "--duration",
            "2",
        ])
        .bench;
        let report = run_bench(&args, Arc::new(AtomicBool::new(false)), |_| {}).unwrap();
        assert!(report.ecu.complete, "{}", report.text());
        assert_eq!(report.ecu.phase.offset_periods, Some(0.5));
        let l = report.ecu.latency_us;
        let t = &report.plant.timing;
        println!(
            "run {k}: plant lateness p50 {:.1} p99 {:.1} us, step p50 {:.1} p99 {:.1} us",
            t.lateness_us.p50, t.lateness_us.p99, t.step_us.p50, t.step_us.p99
        );
        runs.push((l.p50, l.p99, t.step_us.p99));
        cyclictest.push(cyclictest_p99_us());
    }
    for (k, (p50, p99, _)) in runs.iter().enumerate() {
        println!(
            "run {k}: round trip p50 {p50:.1} us ({:.2} period), p99 {p99:.1} us (p50 + {:.1}); \
             cyclictest p99 {:.1} us before, {:.1} us after",
            p50 / PERIOD_US,
            p99 - p50,
            cyclictest[k],
            cyclictest[k + 1]
        );
    }
    let mut tails_within = 0;
    for (k, (p50, p99, step)) in runs.iter().enumerate() {
        let cyclictest = cyclictest[k].max(cyclictest[k + 1]);
        let allowance = 2.0 * cyclictest + step;
        assert!(
            (0.4 * PERIOD_US..=0.7 * PERIOD_US).contains(p50),
            "run {k}: round-trip p50 {p50:.1} us is not within 0.4-0.7 of the period: {runs:?}"
        );
        let within = *p99 <= p50 + allowance;
        println!(
            "run {k}: p99 - p50 = {:.1} us, allowance 2 x {cyclictest:.1} + {step:.1} = \
             {allowance:.1} us: {}",
            p99 - p50,
            if within { "within" } else { "beyond" }
        );
        tails_within += usize::from(within);
    }
    assert!(
        tails_within > RUNS / 2,
        "the round-trip p99 is within p50 + 2 x cyclictest's p99 + the step's p99 in only \
         {tails_within} of {RUNS} runs: {runs:?}"
    );
}
