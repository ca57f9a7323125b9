//! The loop on the real clock, and `rollplant jitter` end to end. Bounds are loose on purpose: the
//! machines are shared and noisy, so only gross failures (a stalled or drifting loop, a panic,
//! empty metrics, malformed output) may fail these tests.

mod common;

use common::rollplant;
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use rollplant::rt::{
    Flow, LogSink, LoopConfig, MonotonicClock, RtOptions, StopReason, TickInfo, spawn_logger,
    spawn_loop,
};

#[test]
fn half_a_second_at_1khz_on_the_real_clock() {
    let (sink, logger) = spawn_logger(4_096, Duration::from_millis(10), |_: TickInfo| {}).unwrap();
    let config = LoopConfig {
        releases: Some(500),
        ..LoopConfig::default()
    };
    let mut acc = 0.0f64;
    let handler = move |t: &TickInfo, log: &mut LogSink<TickInfo>| {
        acc += (t.index as f64).sqrt();
        std::hint::black_box(acc);
        log.send(*t);
        Flow::Continue
    };
    // Refusals (EPERM in a container) are warnings: the loop must run either way.
    let (setup, handle) = spawn_loop(
        RtOptions::default(),
        MonotonicClock::new(),
        config,
        handler,
        sink,
        Arc::new(AtomicBool::new(false)),
    )
    .unwrap();
    eprint!("{setup}");
    let outcome = handle.join().unwrap().unwrap();
    let consumed = logger.join().unwrap();
    let s = &outcome.stats;
    eprintln!(
        "ticks {} overruns {} skipped {} lateness p50 {} us max {} us",
        s.ticks,
        s.overruns,
        s.skipped,
        s.lateness.value_at_quantile(0.5) / 1000,
        s.lateness.max() / 1000
    );
    assert_eq!(outcome.stop, StopReason::Releases);
    assert!(s.ticks >= 250, "only {} of 500 ticks ran", s.ticks);
    assert_eq!(
        s.ticks + s.skipped,
        500,
        "every release either ran or was skipped"
    );
    assert_eq!(s.lateness.len(), s.ticks);
    assert_eq!(s.period_jitter.len(), s.ticks - 1);
    assert_eq!(s.step.len(), s.ticks);
    assert_eq!(outcome.log_sent + outcome.log_dropped, s.ticks);
    assert_eq!(consumed, outcome.log_sent);
}

/// The keys of a JSON object, sorted (serde_json's map does not keep their order).
fn keys(v: &serde_json::Value) -> Vec<&str> {
    v.as_object().unwrap().keys().map(String::as_str).collect()
}

fn sorted(mut k: Vec<&str>) -> Vec<&str> {
    k.sort_unstable();
    k
}

#[test]
fn jitter_json_has_the_documented_shape() {
    let out = rollplant(&["jitter", "--seconds", "0.3", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(out.stdout.starts_with(b"{\"ticks\":"));
    assert_eq!(
        keys(&v),
        sorted(vec![
            "ticks",
            "overruns",
            "lateness_us",
            "period_jitter_us",
            "step_us"
        ])
    );
    for metric in ["lateness_us", "period_jitter_us", "step_us"] {
        assert_eq!(
            keys(&v[metric]),
            sorted(vec!["p50", "p99", "p999", "max"]),
            "{metric}"
        );
        assert!(v[metric]["max"].as_f64().unwrap() >= v[metric]["p50"].as_f64().unwrap());
    }
    assert!(v["ticks"].as_u64().unwrap() >= 150, "{v}");
    assert!(v["step_us"]["max"].as_f64().unwrap() > 0.0);
}

#[test]
fn jitter_rejects_bad_arguments() {
    let out = rollplant(&["jitter", "--seconds=-2"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--seconds"));
    assert!(
        !rollplant(&["jitter", "--vs-cyclictest", "--pairs", "1"])
            .status
            .success()
    );
}

#[test]
fn jitter_vs_cyclictest_reports_ratios() {
    assert!(
        Command::new("cyclictest").arg("--help").output().is_ok(),
        "cyclictest is not installed (Debian rt-tests; scripts/rt-tests.sh installs it)"
    );
    let svg = std::env::temp_dir().join(format!("rollplant-jitter-{}.svg", std::process::id()));
    let out = rollplant(&[
        "jitter",
        "--seconds",
        "0.3",
        "--vs-cyclictest",
        "--json",
        "--svg",
        svg.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        keys(&v),
        sorted(vec![
            "ticks",
            "overruns",
            "lateness_us",
            "period_jitter_us",
            "step_us",
            "cyclictest",
            "ratios",
            "targets_met",
            "pairs"
        ])
    );
    assert_eq!(v["pairs"].as_array().unwrap().len(), 3);
    assert_eq!(v["cyclictest"]["samples"].as_u64().unwrap(), 900);
    assert!(v["ratios"]["p50"].as_f64().unwrap() > 0.0, "{v}");
    let drawn = std::fs::read_to_string(&svg).unwrap();
    std::fs::remove_file(&svg).unwrap();
    assert!(drawn.contains("cyclictest wake-up latency"));
}
