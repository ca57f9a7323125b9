//! The phase-locked bench: `rollplant bench` puts the ECU loop's releases half a period after the
//! plant's, so the steering round trip is the same in every run instead of depending on the
//! random phase of two free-running loops (before: p50 239 us in one run, 36 us in the next).
//!
//! A round trip is `half a period + plant lateness + plant step - ECU lateness - ECU send
//! delay`: the plant applies a command at the first release after its arrival (whenever that
//! tick wakes), the ECU's wake-up shifts the send, the plant's the ROLL_STATE, which goes out
//! within the plant's step (the in-process bus stamps frames when sent). When the ECU wakes more
//! than half a period late, its command misses the next release and waits for the one after:
//! up to a whole period + plant lateness + plant step. So in every run, judged by both
//! loops' own lateness and step times measured in that same run (the machine's load, whatever
//! it was, is in them), and by the union bound on their percentiles:
//! - the p50 lies between `half a period - (ECU lateness p99 + ECU step p99)` and
//!   `half a period + plant lateness p99 + plant step p99` (the phase lock: a loop at another
//!   phase falls outside);
//! - the p99 is at most `half a period + plant lateness p99.9 + plant step p99.9` (plus half a
//!   period when more than 0.1 % of the ECU's wake-ups were more than half a period late): the
//!   round trip adds nothing of its own beyond the wake-ups and the step in its path.
//!
//! cyclictest's p99 (the kernel's own loop at the plant's priority and CPU) is measured before and
//! after the runs and printed beside the loops' lateness, for the reader; nothing is judged
//! against it (it runs outside the runs' seconds, so it cannot speak for them).

mod common;

use rollplant::commands::bench::{BenchArgs, run_bench};
use rollplant::rt::CpuPin;
use rollplant::tools::CyclictestSettings;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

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
    let before = cyclictest_p99_us();
    let mut failures = Vec::new();
    for k in 0..RUNS {
        let channel = format!("bench-phase-{}-{k}", std::process::id());
        let args = common::args_of::<BenchArgs>([
            "bench",
            "--interface",
            "virtual",
            "--channel",
            &channel,
            "--duration",
            "2",
        ]);
        let report = run_bench(&args, Arc::new(AtomicBool::new(false)), |_| {}).unwrap();
        assert!(report.ecu.complete, "{}", report.text());
        assert_eq!(report.ecu.phase.offset_periods, Some(0.5));
        let rt = report.ecu.latency_us;
        let (plant, ecu) = (&report.plant.timing, &report.ecu.ecu_loop);
        let half = 0.5 * PERIOD_US;
        let p50_low = half - (ecu.lateness_us.p99 + ecu.step_us.p99);
        let p50_high = half + plant.lateness_us.p99 + plant.step_us.p99;
        let ecu_late_often = ecu.lateness_us.p999 > half;
        let p99_high = half
            + plant.lateness_us.p999
            + plant.step_us.p999
            + if ecu_late_often { half } else { 0.0 };
        println!(
            "run {k}: round trip p50 {:.1} us ({:.2} period) within [{p50_low:.1}, {p50_high:.1}], \
             p99 {:.1} us <= {p99_high:.1}; plant lateness p50/p99/p99.9 {:.1}/{:.1}/{:.1} us, \
             step p99/p99.9 {:.1}/{:.1} us; ECU lateness p99/p99.9 {:.1}/{:.1} us, step p99 {:.1} us",
            rt.p50,
            rt.p50 / PERIOD_US,
            rt.p99,
            plant.lateness_us.p50,
            plant.lateness_us.p99,
            plant.lateness_us.p999,
            plant.step_us.p99,
            plant.step_us.p999,
            ecu.lateness_us.p99,
            ecu.lateness_us.p999,
            ecu.step_us.p99,
        );
        if !(p50_low..=p50_high).contains(&rt.p50) {
            failures.push(format!(
                "run {k}: round-trip p50 {:.1} us outside [{p50_low:.1}, {p50_high:.1}] us, \
                 which the loops' own wake-ups and steps explain",
                rt.p50
            ));
        }
        if rt.p99 > p99_high {
            failures.push(format!(
                "run {k}: round-trip p99 {:.1} us beyond the {p99_high:.1} us the plant's \
                 wake-ups and steps explain",
                rt.p99
            ));
        }
    }
    let after = cyclictest_p99_us();
    println!(
        "cyclictest p99 (FIFO 80, last CPU, 1.5 s): {before:.1} us before the runs, {after:.1} us \
         after"
    );
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
