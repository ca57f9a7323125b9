//! Per-tick timing histograms (preallocated), their percentiles and an ASCII rendering.

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

use super::stalls::{StallLog, Stalls};
use super::{RtError, TickInfo};

/// Significant decimal digits kept by the histograms: 0.1 % resolution at any magnitude.
const SIGNIFICANT_DIGITS: u8 = 3;

/// Timing of a run of the loop. Values are recorded in nanoseconds.
///
/// The histograms have a fixed range chosen at creation, so recording never allocates; a value
/// above the range is clamped to the highest trackable value.
#[derive(Debug, Clone)]
pub struct LoopStats {
    /// Release lateness: wake-up time minus deadline.
    pub lateness: Histogram<u64>,
    /// Period jitter: |time between consecutive executed wake-ups - nominal period|. A skip shows
    /// here as well as in the overrun count.
    pub period_jitter: Histogram<u64>,
    /// Execution time of the tick handler.
    pub step: Histogram<u64>,
    /// Ticks executed.
    pub ticks: u64,
    /// Ticks that woke more than one period late.
    pub overruns: u64,
    /// Releases skipped after overruns (all the overdue ones under the skip policy, those beyond
    /// the bound under catch-up).
    pub skipped: u64,
    /// Catch-up ticks: overdue releases run back to back after a late wake-up.
    pub caught_up: u64,
    /// Wake-ups with more overdue releases than the catch-up bound (releases were skipped).
    pub reanchors: u64,
    /// Largest model-time lag at any tick's wake-up: wall time since release 0 minus model
    /// time, ns.
    pub max_model_lag_ns: u64,
    /// Model time at the start of the last tick (its index times the period), ns.
    pub model_time_ns: u64,
    /// Wall time from release 0 to the wake-up of the last tick, ns: minus `model_time_ns`, the
    /// model-time lag at the end of the run.
    pub wall_time_ns: u64,
    /// Ticks whose handler finished after the next release's deadline.
    pub deadline_misses: u64,
    /// Gaps of more than two periods between consecutive wake-ups.
    pub stalls: StallLog,
}

/// The summary figures of one histogram, in microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Largest value recorded.
    pub max: f64,
}

impl Percentiles {
    /// The percentiles of `histogram` (nanoseconds) in microseconds; all 0 when it is empty.
    pub fn of(histogram: &Histogram<u64>) -> Self {
        let us = |ns: u64| ns as f64 / 1_000.0;
        Self {
            p50: us(histogram.value_at_quantile(0.50)),
            p99: us(histogram.value_at_quantile(0.99)),
            p999: us(histogram.value_at_quantile(0.999)),
            max: us(histogram.max()),
        }
    }
}

/// A loop's timing in summary: counts and percentiles (us), for reports (and read back from
/// them).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LoopTiming {
    /// Ticks executed.
    pub ticks: u64,
    /// Ticks that started more than a period late.
    pub overruns: u64,
    /// Releases skipped after overruns.
    pub skipped_releases: u64,
    /// Catch-up ticks (overdue releases run back to back).
    pub caught_up_steps: u64,
    /// Wake-ups beyond the catch-up bound, after which model time lags wall time for good.
    pub reanchors: u64,
    /// Largest model-time lag (wall time since start minus model time) at any tick, s.
    pub max_model_lag_s: f64,
    /// Model time at the last tick, s (its index times the period).
    pub model_time_s: f64,
    /// Wall time from the first release to the last tick's wake-up, s.
    pub wall_time_s: f64,
    /// Release lateness, us.
    pub lateness_us: Percentiles,
    /// Period jitter, us.
    pub period_jitter_us: Percentiles,
    /// Tick execution time, us.
    pub step_us: Percentiles,
    /// The loop's stalls: gaps of more than two periods between consecutive wake-ups.
    pub stalls: Stalls,
}

impl LoopTiming {
    /// The summary of `stats`.
    pub fn of(stats: &LoopStats) -> Self {
        Self {
            ticks: stats.ticks,
            overruns: stats.overruns,
            skipped_releases: stats.skipped,
            caught_up_steps: stats.caught_up,
            reanchors: stats.reanchors,
            max_model_lag_s: stats.max_model_lag_ns as f64 * 1e-9,
            model_time_s: stats.model_time_ns as f64 * 1e-9,
            wall_time_s: stats.wall_time_ns as f64 * 1e-9,
            lateness_us: Percentiles::of(&stats.lateness),
            period_jitter_us: Percentiles::of(&stats.period_jitter),
            step_us: Percentiles::of(&stats.step),
            stalls: Stalls::of(&stats.stalls),
        }
    }

    /// One line: ticks, overruns and lateness percentiles.
    pub fn line(&self) -> String {
        let l = &self.lateness_us;
        format!(
            "{} ticks, {} overruns ({} caught up, {} releases skipped, {} re-anchorings, max model lag {:.3} ms); lateness p50 {:.1}, p99 {:.1}, p99.9 {:.1}, max {:.1} us; step p99 {:.1} us; {} stalls over 2 periods (longest {:.1} ms)",
            self.ticks,
            self.overruns,
            self.caught_up_steps,
            self.skipped_releases,
            self.reanchors,
            self.max_model_lag_s * 1e3,
            l.p50,
            l.p99,
            l.p999,
            l.max,
            self.step_us.p99,
            self.stalls.count,
            self.stalls.longest_ms()
        )
    }
}

/// The default histogram range: 10 s, far beyond any stall worth telling apart.
pub(crate) const HISTOGRAM_MAX_NS: u64 = 10_000_000_000;

/// A nanosecond histogram from 1 ns to `highest_ns` that never resizes.
pub(crate) fn fixed_histogram(highest_ns: u64) -> Result<Histogram<u64>, RtError> {
    Histogram::new_with_bounds(1, highest_ns.max(2), SIGNIFICANT_DIGITS).map_err(|e| {
        RtError::Histogram {
            highest_ns,
            reason: e.to_string(),
        }
    })
}

impl LoopStats {
    /// Empty statistics whose histograms track values up to `highest_ns`.
    pub fn new(highest_ns: u64) -> Result<Self, RtError> {
        Ok(Self {
            lateness: fixed_histogram(highest_ns)?,
            period_jitter: fixed_histogram(highest_ns)?,
            step: fixed_histogram(highest_ns)?,
            ticks: 0,
            overruns: 0,
            skipped: 0,
            caught_up: 0,
            reanchors: 0,
            max_model_lag_ns: 0,
            model_time_ns: 0,
            wall_time_ns: 0,
            deadline_misses: 0,
            stalls: StallLog::default(),
        })
    }

    /// Records one executed tick; `previous_wake_ns` is the wake-up of the tick before it, if any,
    /// and `step_end_ns` when its handler returned. Does not allocate.
    pub fn record(&mut self, tick: &TickInfo, previous_wake_ns: Option<u64>, step_end_ns: u64) {
        self.ticks += 1;
        self.lateness.saturating_record(tick.lateness_ns);
        if let Some(previous) = previous_wake_ns {
            let actual = tick.wake_ns.saturating_sub(previous);
            self.period_jitter
                .saturating_record(actual.abs_diff(tick.period_ns));
            self.stalls
                .record(tick.wall_time_ns(), actual, tick.period_ns);
        }
        self.step
            .saturating_record(step_end_ns.saturating_sub(tick.wake_ns));
        if tick.overrun() {
            self.overruns += 1;
        }
        self.skipped += tick.skipped;
        self.caught_up += u64::from(tick.catch_up);
        self.reanchors += u64::from(tick.reanchored);
        self.max_model_lag_ns = self.max_model_lag_ns.max(tick.model_lag_ns());
        self.model_time_ns = tick.model_time_ns();
        self.wall_time_ns = tick.wall_time_ns();
        if step_end_ns > tick.deadline_ns.saturating_add(tick.period_ns) {
            self.deadline_misses += 1;
        }
    }

    /// Adds another run's figures to these (histograms are merged value by value).
    pub fn merge(&mut self, other: &LoopStats) {
        // Both sides come from `fixed_histogram`, so `add` only fails for a value beyond this
        // side's range; clamp those like the loop does instead of losing them.
        for (mine, theirs) in [
            (&mut self.lateness, &other.lateness),
            (&mut self.period_jitter, &other.period_jitter),
            (&mut self.step, &other.step),
        ] {
            if mine.add(theirs).is_err() {
                for v in theirs.iter_recorded() {
                    mine.saturating_record_n(v.value_iterated_to(), v.count_at_value());
                }
            }
        }
        self.ticks += other.ticks;
        self.overruns += other.overruns;
        self.skipped += other.skipped;
        self.caught_up += other.caught_up;
        self.reanchors += other.reanchors;
        self.max_model_lag_ns = self.max_model_lag_ns.max(other.max_model_lag_ns);
        // The figures of the last tick: the later run's.
        self.model_time_ns = other.model_time_ns;
        self.wall_time_ns = other.wall_time_ns;
        self.deadline_misses += other.deadline_misses;
        self.stalls.merge(&other.stalls);
    }
}

/// Bucket edges of the ASCII histogram in microseconds: a 1-2-5 series.
const ASCII_EDGES_US: [u64; 16] = [
    0, 1, 2, 5, 10, 20, 50, 100, 200, 500, 1_000, 2_000, 5_000, 10_000, 20_000, 50_000,
];
const ASCII_BAR_WIDTH: usize = 40;

/// A text histogram of `histogram` (nanoseconds) in 1-2-5 microsecond buckets, from the first to
/// the last non-empty bucket, with counts and shares.
pub fn ascii_histogram(title: &str, histogram: &Histogram<u64>) -> String {
    let mut counts = [0u64; ASCII_EDGES_US.len()];
    for v in histogram.iter_recorded() {
        let us = v.value_iterated_to() / 1_000;
        let bucket = ASCII_EDGES_US
            .iter()
            .rposition(|&edge| us >= edge)
            .unwrap_or(0);
        counts[bucket] += v.count_at_value();
    }
    let total = histogram.len().max(1);
    let mut out = format!("{title} (us, {} samples)\n", histogram.len());
    let Some(first) = counts.iter().position(|&c| c > 0) else {
        out.push_str("  (no samples)\n");
        return out;
    };
    let last = counts.iter().rposition(|&c| c > 0).unwrap_or(first);
    let largest = counts.iter().copied().max().unwrap_or(1).max(1);
    for i in first..=last {
        let range = match ASCII_EDGES_US.get(i + 1) {
            Some(upper) => format!("{:>6} - {:<6}", ASCII_EDGES_US[i], upper),
            None => format!("{:>6} +       ", ASCII_EDGES_US[i]),
        };
        let mut width = (counts[i] as u128 * ASCII_BAR_WIDTH as u128 / largest as u128) as usize;
        if counts[i] > 0 {
            width = width.max(1);
        }
        let row = format!(
            "  {range} {:>9} {:>7.3}% {}",
            counts[i],
            counts[i] as f64 * 100.0 / total as f64,
            "#".repeat(width)
        );
        out.push_str(row.trim_end());
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tick(index: u64, lateness_ns: u64, skipped: u64) -> TickInfo {
        TickInfo {
            index,
            release: index,
            deadline_ns: index * 1_000_000,
            wake_ns: index * 1_000_000 + lateness_ns,
            lateness_ns,
            period_ns: 1_000_000,
            skipped,
            catch_up: false,
            backlog: 0,
            reanchored: false,
            overrun: skipped > 0,
        }
    }

    #[test]
    fn records_lateness_jitter_step_and_overruns() {
        let mut s = LoopStats::new(1_000_000_000).unwrap();
        let a = tick(0, 10_000, 0);
        s.record(&a, None, a.wake_ns + 2_000);
        let b = tick(1, 1_500_000, 1);
        s.record(&b, Some(a.wake_ns), b.wake_ns + 700_000);
        assert_eq!(s.ticks, 2);
        assert_eq!((s.overruns, s.skipped), (1, 1));
        assert_eq!(
            s.deadline_misses, 1,
            "tick 1 ended 1.2 ms after its deadline"
        );
        assert_eq!(s.lateness.len(), 2);
        assert_eq!(s.period_jitter.len(), 1, "the first tick has no period");
        assert!(s.period_jitter.equivalent(s.period_jitter.max(), 1_490_000));
        assert!(s.step.equivalent(s.step.max(), 700_000));
        let p = Percentiles::of(&s.lateness);
        assert!((p.p50 - 10.0).abs() < 0.02, "p50 {}", p.p50);
        assert!((p.max - 1500.0).abs() < 2.0, "max {}", p.max);
    }

    #[test]
    fn out_of_range_values_are_clamped_not_lost() {
        let mut s = LoopStats::new(1_000_000).unwrap();
        let t = tick(0, 5_000_000, 4);
        s.record(&t, None, t.wake_ns);
        assert_eq!(s.lateness.len(), 1);
        assert!(s.lateness.max() <= 1_001_000);
    }

    #[test]
    fn merge_adds_counts_and_histograms() {
        let mut a = LoopStats::new(1_000_000_000).unwrap();
        let mut b = LoopStats::new(1_000_000_000).unwrap();
        let t = tick(0, 30_000, 0);
        a.record(&t, None, t.wake_ns);
        let u = tick(1, 3_000_000, 2);
        b.record(&u, Some(t.wake_ns), u.wake_ns);
        a.merge(&b);
        assert_eq!((a.ticks, a.overruns, a.skipped), (2, 1, 2));
        assert_eq!(a.lateness.len(), 2);
    }

    #[test]
    fn ascii_histogram_lists_non_empty_range() {
        let mut h = fixed_histogram(1_000_000_000).unwrap();
        h.record_n(25_000, 90).unwrap();
        h.record_n(1_200_000, 10).unwrap();
        let text = ascii_histogram("lateness", &h);
        assert!(text.starts_with("lateness (us, 100 samples)"));
        assert!(text.contains("90  90.000%"), "{text}");
        assert!(text.contains("10  10.000%"), "{text}");
        assert_eq!(
            text.lines().count(),
            1 + 6,
            "buckets 20-50 .. 1000-2000:\n{text}"
        );
        assert!(ascii_histogram("x", &fixed_histogram(10).unwrap()).contains("no samples"));
    }
}
