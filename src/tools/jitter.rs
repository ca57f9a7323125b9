//! `rollplant jitter`: runs the loop with a workload and reports its timing, optionally against
//! cyclictest run alternately under matched settings on the same machine.
//!
//! Only ratios to cyclictest from the same sitting mean anything on a shared, noisy machine, so
//! `--vs-cyclictest` interleaves the runs (loop, cyclictest, cyclictest, loop, ...: the order flips
//! every pair so that a load that grows or fades during the sitting hits both alike).

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context, bail};
use serde::Serialize;

use super::{CyclictestRun, CyclictestSettings, write_svg_histograms};
use crate::rt::RtError;
use crate::rt::stats::{HISTOGRAM_MAX_NS, fixed_histogram};
use crate::rt::{
    Flow, LogSink, LoopConfig, LoopStats, MonotonicClock, OverrunPolicy, Percentiles, RtOptions,
    SetupReport, TickHandler, TickInfo, ascii_histogram, spawn_logger, spawn_loop,
};
use hdrhistogram::Histogram;

/// The work done on every tick of the measured loop.
pub type Workload = Box<dyn FnMut(&TickInfo) + Send>;

/// Iterations of the stand-in workload's inner loop; about 1 us on the 2-core development VM.
const STAND_IN_ITERATIONS: usize = 150;

/// A stand-in for the plant's per-tick work: a fixed amount of floating-point arithmetic (about
/// 1 us). It is *not* the model: `rollplant jitter` should be given the model step plus a virtual
/// CAN bus round trip in its place.
pub fn stand_in_workload() -> Workload {
    let mut state = [0.5f64; 8];
    Box::new(move |_tick| {
        let (a, b) = std::hint::black_box((0.999_99f64, 1e-6f64));
        for _ in 0..STAND_IN_ITERATIONS {
            for x in state.iter_mut() {
                *x = *x * a + b;
            }
        }
        std::hint::black_box(&mut state);
    })
}

/// What `rollplant jitter` measures and how it reports (the command line's `JitterArgs`).
#[derive(Debug, Clone)]
pub struct JitterSettings {
    /// Length of each loop run (and of each cyclictest run), s.
    pub seconds: f64,
    /// Loop period, us (at least 1).
    pub period_us: u64,
    /// Real-time set-up of the loop (and of cyclictest).
    pub rt: RtOptions,
    /// The loop's clock, with its spin margin.
    pub clock: MonotonicClock,
    /// Send a per-tick record to the logging thread (off: to see what logging costs).
    pub log_ticks: bool,
    /// Print one JSON object instead of the text report.
    pub json: bool,
    /// Also write the histograms to this SVG file.
    pub svg: Option<PathBuf>,
    /// Compare with cyclictest under matched settings, run alternately with the loop.
    pub vs_cyclictest: bool,
    /// Loop/cyclictest pairs with `vs_cyclictest` (at least 3).
    pub pairs: u32,
    /// The cyclictest program.
    pub cyclictest: String,
}

impl JitterSettings {
    fn releases(&self) -> anyhow::Result<u64> {
        if !(self.seconds.is_finite() && self.seconds > 0.0) {
            bail!(
                "--seconds must be a positive number of seconds, got {}",
                self.seconds
            );
        }
        let releases = (self.seconds * 1e6 / self.period_us as f64).round();
        if !(1.0..=1e12).contains(&releases) {
            bail!(
                "--seconds {} at --period-us {} gives {releases} ticks; need 1 to 10^12",
                self.seconds,
                self.period_us
            );
        }
        Ok(releases as u64)
    }
}

/// Loop figures as printed by `--json`.
#[derive(Debug, Clone, Serialize)]
pub struct JitterSummary {
    /// Ticks executed (all loop runs together).
    pub ticks: u64,
    /// Ticks that woke more than one period late.
    pub overruns: u64,
    /// Release lateness percentiles.
    pub lateness_us: Percentiles,
    /// Period jitter percentiles.
    pub period_jitter_us: Percentiles,
    /// Step execution time percentiles.
    pub step_us: Percentiles,
    /// The cyclictest comparison, with `--vs-cyclictest`.
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub comparison: Option<Comparison>,
}

/// Loop versus cyclictest, pooled over all pairs and pair by pair.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    /// cyclictest's pooled figures.
    pub cyclictest: CyclictestSummary,
    /// Loop / cyclictest, pooled; `null` where cyclictest's figure is 0.
    pub ratios: Ratios,
    /// Whether the issue's targets hold: p50 ratio <= 1.3, p99 ratio <= 2, overruns <= 2x
    /// cyclictest's late wake-ups.
    pub targets_met: TargetsMet,
    /// Each pair on its own, in the order run.
    pub pairs: Vec<PairSummary>,
}

/// cyclictest's figures.
#[derive(Debug, Clone, Serialize)]
pub struct CyclictestSummary {
    /// The command line of one run.
    pub command: String,
    /// Wake-ups measured.
    pub samples: u64,
    /// Wake-ups at least one interval late.
    pub late_wakeups: u64,
    /// Wake-up latency percentiles.
    pub lateness_us: Percentiles,
}

/// Loop / cyclictest ratios.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Ratios {
    /// Lateness p50.
    pub p50: Option<f64>,
    /// Lateness p99.
    pub p99: Option<f64>,
    /// Lateness p99.9.
    pub p999: Option<f64>,
    /// Lateness max.
    pub max: Option<f64>,
    /// Loop overruns / cyclictest late wake-ups.
    pub overruns: Option<f64>,
}

/// The issue's targets, each checked.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct TargetsMet {
    /// p50 lateness ratio <= 1.3.
    pub p50: bool,
    /// p99 lateness ratio <= 2.
    pub p99: bool,
    /// Loop overruns <= 2 x cyclictest late wake-ups.
    pub overruns: bool,
}

/// One loop run and its cyclictest partner.
#[derive(Debug, Clone, Serialize)]
pub struct PairSummary {
    /// Loop lateness percentiles.
    pub loop_lateness_us: Percentiles,
    /// cyclictest lateness percentiles.
    pub cyclictest_lateness_us: Percentiles,
    /// Loop overruns.
    pub loop_overruns: u64,
    /// cyclictest late wake-ups.
    pub cyclictest_late_wakeups: u64,
    /// Loop / cyclictest for this pair.
    pub ratios: Ratios,
}

fn ratio(a: f64, b: f64) -> Option<f64> {
    (b > 0.0).then(|| a / b)
}

fn ratios(loop_p: &Percentiles, loop_overruns: u64, ct_p: &Percentiles, ct_late: u64) -> Ratios {
    Ratios {
        p50: ratio(loop_p.p50, ct_p.p50),
        p99: ratio(loop_p.p99, ct_p.p99),
        p999: ratio(loop_p.p999, ct_p.p999),
        max: ratio(loop_p.max, ct_p.max),
        overruns: ratio(loop_overruns as f64, ct_late as f64),
    }
}

/// Everything one `rollplant jitter` produced.
#[derive(Debug, Clone)]
pub struct JitterReport {
    /// The figures (what `--json` prints).
    pub summary: JitterSummary,
    /// The loop's pooled statistics.
    pub stats: LoopStats,
    /// The set-up report of the first loop run.
    pub setup: SetupReport,
    /// Log records dropped by the loop (all runs).
    pub log_dropped: u64,
    /// Whether Ctrl-C cut the measurement short.
    pub interrupted: bool,
}

struct JitterHandler {
    workload: Workload,
    log_ticks: bool,
}

impl TickHandler<TickInfo> for JitterHandler {
    fn tick(&mut self, tick: &TickInfo, log: &mut LogSink<TickInfo>) -> Flow {
        (self.workload)(tick);
        // The per-tick record goes down the same non-blocking path as the plant's logs.
        if self.log_ticks {
            log.send(*tick);
        }
        Flow::Continue
    }
}

struct LoopRun {
    stats: LoopStats,
    setup: SetupReport,
    log_dropped: u64,
    workload: Workload,
}

const LOG_CAPACITY: usize = 4_096;
const LOG_POLL: Duration = Duration::from_millis(10);

fn run_loop_once(
    args: &JitterSettings,
    releases: u64,
    workload: Workload,
    stop: &Arc<AtomicBool>,
) -> anyhow::Result<LoopRun> {
    let (sink, logger) = spawn_logger(LOG_CAPACITY, LOG_POLL, |_: TickInfo| {})?;
    let config = LoopConfig {
        period_ns: args.period_us * 1_000,
        releases: Some(releases),
        // cyclictest's rule, so that the overrun counts compare like for like.
        overrun: OverrunPolicy::Skip,
        ..LoopConfig::default()
    };
    let handler = JitterHandler {
        workload,
        log_ticks: args.log_ticks,
    };
    let (setup, handle) = spawn_loop(args.rt, args.clock, config, handler, sink, Arc::clone(stop))?;
    let outcome = handle
        .join()
        .map_err(|_| anyhow::anyhow!("the loop thread panicked"))??;
    logger.join()?;
    Ok(LoopRun {
        stats: outcome.stats,
        setup,
        log_dropped: outcome.log_dropped,
        workload: outcome.handler.workload,
    })
}

/// All runs' latencies in one histogram.
fn pool_lateness(runs: &[CyclictestRun]) -> Result<Histogram<u64>, RtError> {
    let mut pooled = fixed_histogram(HISTOGRAM_MAX_NS)?;
    for run in runs {
        for v in run.lateness.iter_recorded() {
            pooled.saturating_record_n(v.value_iterated_to(), v.count_at_value());
        }
    }
    Ok(pooled)
}

/// Measures the loop running `workload` on every tick, prints the report (text, or JSON with
/// `--json`) and returns it. `stop` (e.g. from [`crate::rt::stop_on_ctrl_c`]) ends the measurement at
/// the next tick boundary.
pub fn run(
    args: &JitterSettings,
    mut workload: Workload,
    stop: Arc<AtomicBool>,
) -> anyhow::Result<JitterReport> {
    let releases = args.releases()?;
    let options = &args.rt;
    let cyclictest = args.vs_cyclictest.then(|| CyclictestSettings {
        program: args.cyclictest.clone(),
        interval_us: args.period_us,
        loops: releases,
        fifo_priority: options.fifo_priority,
        cpu: options.cpu.resolve(),
        lock_memory: options.lock_memory,
        hold_dma_latency: options.hold_dma_latency,
        histogram_us: 20_000.max(2 * args.period_us),
    });
    let pairs = if cyclictest.is_some() { args.pairs } else { 1 };

    let mut pooled: Option<LoopStats> = None;
    let mut setup: Option<SetupReport> = None;
    let mut log_dropped = 0;
    let mut ct_runs: Vec<CyclictestRun> = Vec::new();
    let mut pair_summaries = Vec::new();
    for pair in 0..pairs {
        let loop_first = pair % 2 == 0;
        let mut ct_run = None;
        let mut loop_run = None;
        for loop_turn in [loop_first, !loop_first] {
            if stop.load(Ordering::Acquire) {
                break;
            }
            if loop_turn {
                let run = run_loop_once(args, releases, workload, &stop)?;
                if setup.is_none() {
                    eprint!("{}", run.setup);
                    setup = Some(run.setup.clone());
                }
                workload = run.workload;
                loop_run = Some((run.stats, run.log_dropped));
            } else if let Some(settings) = &cyclictest {
                ct_run = Some(settings.run()?);
            }
        }
        let Some((stats, dropped)) = loop_run else {
            break;
        };
        log_dropped += dropped;
        if let Some(ct) = ct_run {
            let lp = Percentiles::of(&stats.lateness);
            let cp = Percentiles::of(&ct.lateness);
            if !args.json {
                eprintln!(
                    "pair {}/{pairs}: lateness p50 {:.1} vs {:.1} us, p99 {:.1} vs {:.1} us, overruns {} vs {}",
                    pair + 1,
                    lp.p50,
                    cp.p50,
                    lp.p99,
                    cp.p99,
                    stats.overruns,
                    ct.late_wakeups
                );
            }
            pair_summaries.push(PairSummary {
                loop_lateness_us: lp,
                cyclictest_lateness_us: cp,
                loop_overruns: stats.overruns,
                cyclictest_late_wakeups: ct.late_wakeups,
                ratios: ratios(&lp, stats.overruns, &cp, ct.late_wakeups),
            });
            ct_runs.push(ct);
        }
        match &mut pooled {
            Some(p) => p.merge(&stats),
            None => pooled = Some(stats),
        }
    }
    let interrupted = stop.load(Ordering::Acquire);
    let Some(stats) = pooled else {
        bail!("stopped before the first loop run finished");
    };

    let comparison = match (&cyclictest, ct_runs.first()) {
        (Some(settings), Some(_)) => {
            let ct_hist = pool_lateness(&ct_runs)?;
            let late: u64 = ct_runs.iter().map(|r| r.late_wakeups).sum();
            let samples: u64 = ct_runs.iter().map(|r| r.samples).sum();
            let cp = Percentiles::of(&ct_hist);
            let lp = Percentiles::of(&stats.lateness);
            let r = ratios(&lp, stats.overruns, &cp, late);
            Some(Comparison {
                cyclictest: CyclictestSummary {
                    command: format!("{} {}", settings.program, settings.args().join(" ")),
                    samples,
                    late_wakeups: late,
                    lateness_us: cp,
                },
                ratios: r,
                targets_met: TargetsMet {
                    p50: r.p50.is_some_and(|x| x <= 1.3),
                    p99: r.p99.is_some_and(|x| x <= 2.0),
                    overruns: stats.overruns <= 2 * late,
                },
                pairs: pair_summaries,
            })
        }
        _ => None,
    };

    let summary = JitterSummary {
        ticks: stats.ticks,
        overruns: stats.overruns,
        lateness_us: Percentiles::of(&stats.lateness),
        period_jitter_us: Percentiles::of(&stats.period_jitter),
        step_us: Percentiles::of(&stats.step),
        comparison,
    };
    let report = JitterReport {
        summary,
        stats,
        setup: setup.unwrap_or_default(),
        log_dropped,
        interrupted,
    };

    if let Some(path) = &args.svg {
        let mut panels = vec![
            ("loop release lateness", &report.stats.lateness),
            ("loop period jitter", &report.stats.period_jitter),
            ("loop step time", &report.stats.step),
        ];
        let ct_first = ct_runs.first().map(|r| &r.lateness);
        if let Some(h) = ct_first {
            panels.push(("cyclictest wake-up latency (first run)", h));
        }
        write_svg_histograms(path, &panels)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if args.json {
        println!("{}", serde_json::to_string(&report.summary)?);
    } else {
        print!(
            "{}",
            text_report(args, releases * u64::from(pairs), &report)
        );
    }
    Ok(report)
}

fn percentile_row(name: &str, p: &Percentiles) -> String {
    format!(
        "  {name:<22} {:>10.1} {:>10.1} {:>10.1} {:>10.1}\n",
        p.p50, p.p99, p.p999, p.max
    )
}

fn ratio_cell(r: Option<f64>) -> String {
    r.map_or_else(|| "-".to_string(), |x| format!("{x:.2}"))
}

fn text_report(args: &JitterSettings, expected_ticks: u64, report: &JitterReport) -> String {
    let s = &report.summary;
    let st = &report.stats;
    let mut out = format!(
        "loop: {} ticks of {} expected at {} us, {} overruns ({} releases skipped), {} deadline misses, {} log records dropped{}\n",
        s.ticks,
        expected_ticks,
        args.period_us,
        s.overruns,
        st.skipped,
        st.deadline_misses,
        report.log_dropped,
        if report.interrupted {
            " (interrupted)"
        } else {
            ""
        }
    );
    out.push_str(&format!(
        "  {:<22} {:>10} {:>10} {:>10} {:>10}\n",
        "(us)", "p50", "p99", "p99.9", "max"
    ));
    out.push_str(&percentile_row("release lateness", &s.lateness_us));
    out.push_str(&percentile_row("period jitter", &s.period_jitter_us));
    out.push_str(&percentile_row("step time", &s.step_us));
    if let Some(c) = &s.comparison {
        out.push_str(&percentile_row(
            "cyclictest latency",
            &c.cyclictest.lateness_us,
        ));
        out.push_str(&format!(
            "  {:<22} {:>10} {:>10} {:>10} {:>10}\n",
            "ratio loop/cyclictest",
            ratio_cell(c.ratios.p50),
            ratio_cell(c.ratios.p99),
            ratio_cell(c.ratios.p999),
            ratio_cell(c.ratios.max)
        ));
        out.push_str(&format!(
            "overruns {} vs cyclictest wake-ups later than a period {} (of {}): ratio {}\n",
            s.overruns,
            c.cyclictest.late_wakeups,
            c.cyclictest.samples,
            ratio_cell(c.ratios.overruns)
        ));
        out.push_str(&format!(
            "targets (p50 <= 1.3, p99 <= 2, overruns <= 2x): p50 {}, p99 {}, overruns {}\n",
            met(c.targets_met.p50),
            met(c.targets_met.p99),
            met(c.targets_met.overruns)
        ));
        out.push_str(&format!("cyclictest: {}\n", c.cyclictest.command));
    }
    out.push('\n');
    out.push_str(&ascii_histogram("release lateness", &st.lateness));
    out
}

fn met(ok: bool) -> &'static str {
    if ok { "met" } else { "MISSED" }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings(seconds: f64) -> JitterSettings {
        JitterSettings {
            seconds,
            period_us: 1000,
            rt: RtOptions::default(),
            clock: MonotonicClock::default(),
            log_ticks: true,
            json: false,
            svg: None,
            vs_cyclictest: false,
            pairs: 3,
            cyclictest: "cyclictest".to_owned(),
        }
    }

    #[test]
    fn a_length_that_gives_no_whole_tick_is_refused_clearly() {
        let e = settings(-1.0).releases().unwrap_err();
        assert!(e.to_string().contains("--seconds"), "{e}");
        assert!(settings(f64::NAN).releases().is_err());
        assert!(settings(1e-9).releases().is_err());
        assert_eq!(settings(0.5).releases().unwrap(), 500);
    }

    #[test]
    fn json_has_exactly_the_documented_keys() {
        let p = Percentiles {
            p50: 1.0,
            p99: 2.0,
            p999: 3.0,
            max: 4.0,
        };
        let s = JitterSummary {
            ticks: 10,
            overruns: 1,
            lateness_us: p,
            period_jitter_us: p,
            step_us: p,
            comparison: None,
        };
        assert_eq!(
            serde_json::to_string(&s).unwrap(),
            r#"{"ticks":10,"overruns":1,"lateness_us":{"p50":1.0,"p99":2.0,"p999":3.0,"max":4.0},"period_jitter_us":{"p50":1.0,"p99":2.0,"p999":3.0,"max":4.0},"step_us":{"p50":1.0,"p99":2.0,"p999":3.0,"max":4.0}}"#
        );
    }

    fn cyclictest_output(bucket_us: u64, max_us: u64) -> String {
        format!(
            "{bucket_us:06} 000010\n019999 000000\n# Total: 000000010\n# Max Latencies: {max_us:05}\n# Histogram Overflows: 00001\n"
        )
    }

    #[test]
    fn pooled_cyclictest_keeps_the_largest_maximum() {
        let a = CyclictestRun::parse(&cyclictest_output(1_500, 5_000), 1_000).unwrap();
        let b = CyclictestRun::parse(&cyclictest_output(30, 90_000), 1_000).unwrap();
        let pooled = pool_lateness(&[a, b]).unwrap();
        assert_eq!(pooled.len(), 22);
        let max_us = Percentiles::of(&pooled).max;
        assert!((max_us - 90_000.0).abs() < 100.0, "max {max_us}");
    }

    #[test]
    fn ratios_are_null_when_cyclictest_reports_zero() {
        let l = Percentiles {
            p50: 30.0,
            p99: 200.0,
            p999: 900.0,
            max: 5000.0,
        };
        let c = Percentiles {
            p50: 25.0,
            p99: 100.0,
            p999: 0.0,
            max: 2500.0,
        };
        let r = ratios(&l, 3, &c, 0);
        assert_eq!(
            (r.p50, r.p99, r.p999, r.max, r.overruns),
            (Some(1.2), Some(2.0), None, Some(2.0), None)
        );
    }
}
