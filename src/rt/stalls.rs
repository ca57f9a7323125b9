//! The loop's stalls: gaps between consecutive wake-ups of more than two periods (the OS did not
//! run the loop, or a tick ran long), each with when it ended and how long it was, kept without
//! allocating.
//!
//! A stall is what explains what a loaded machine does to a bus: a sender whose loop stalled for
//! 16 ms makes a continuous 4-bit counter look wrapped (CounterJump), one that stalled for 60 ms
//! times out. Tests and reports judge those consequences against the stalls measured in the same
//! run, never against the hope that no stall happened.

use serde::{Deserialize, Serialize};

/// How many stalls a run keeps: the longest ones (every stall is counted).
pub const STALLS_KEPT: usize = 32;

/// One stall: the gap between a tick's wake-up and the previous one's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StallNs {
    /// Wall time from release 0 to the wake-up that ended the gap, ns.
    pub end_ns: u64,
    /// The gap, ns.
    pub gap_ns: u64,
}

/// The longest stalls of a run in a fixed array, and the count of all of them. Recording never
/// allocates; a stall shorter than every kept one when the array is full is only counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StallLog {
    kept: [StallNs; STALLS_KEPT],
    len: usize,
    count: u64,
}

impl Default for StallLog {
    fn default() -> Self {
        Self {
            kept: [StallNs::default(); STALLS_KEPT],
            len: 0,
            count: 0,
        }
    }
}

impl StallLog {
    /// Records the gap `gap_ns` between two wake-ups of a loop of period `period_ns`, ending at
    /// `end_ns`: a stall if it is longer than two periods.
    pub fn record(&mut self, end_ns: u64, gap_ns: u64, period_ns: u64) {
        if gap_ns <= period_ns.saturating_mul(2) {
            return;
        }
        self.count += 1;
        let stall = StallNs { end_ns, gap_ns };
        if self.len < STALLS_KEPT {
            self.kept[self.len] = stall;
            self.len += 1;
            return;
        }
        let (shortest, _) = self
            .kept
            .iter()
            .enumerate()
            .fold((0, u64::MAX), |(k, g), (i, s)| {
                if s.gap_ns < g { (i, s.gap_ns) } else { (k, g) }
            });
        if self.kept[shortest].gap_ns < gap_ns {
            self.kept[shortest] = stall;
        }
    }

    /// Every stall recorded, kept or not.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The kept stalls (the longest ones), in the order they happened.
    pub fn kept(&self) -> Vec<StallNs> {
        let mut v = self.kept[..self.len].to_vec();
        v.sort_by_key(|s| s.end_ns);
        v
    }

    /// Adds another run's stalls (their times stay on that run's clock).
    pub fn merge(&mut self, other: &StallLog) {
        let count = self.count + other.count;
        for s in &other.kept[..other.len] {
            // Any gap recorded here is a stall; the period only sets the threshold.
            self.record(s.end_ns, s.gap_ns, 0);
        }
        self.count = count;
    }
}

/// One stall, for reports.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stall {
    /// Wall time from the loop's first release to the wake-up that ended the stall, s.
    pub end_s: f64,
    /// The gap between the two wake-ups, ms.
    pub gap_ms: f64,
}

/// A run's stalls in summary.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Stalls {
    /// Gaps of more than two periods between consecutive wake-ups.
    pub count: u64,
    /// The longest of them (at most [`STALLS_KEPT`]), in the order they happened.
    pub longest: Vec<Stall>,
}

impl Stalls {
    /// The summary of `log`.
    pub fn of(log: &StallLog) -> Self {
        Self {
            count: log.count(),
            longest: log
                .kept()
                .iter()
                .map(|s| Stall {
                    end_s: s.end_ns as f64 * 1e-9,
                    gap_ms: s.gap_ns as f64 * 1e-6,
                })
                .collect(),
        }
    }

    /// At most how many stalls were longer than `gap_s`: exact while fewer than all kept ones
    /// are, else every stall counted (an upper bound, which is what explaining a consequence
    /// by a stall needs).
    pub fn longer_than(&self, gap_s: f64) -> u64 {
        let kept = self
            .longest
            .iter()
            .filter(|s| s.gap_ms * 1e-3 > gap_s)
            .count();
        if kept == self.longest.len() && self.count > kept as u64 {
            self.count
        } else {
            kept as u64
        }
    }

    /// The longest stall, ms (0 without any).
    pub fn longest_ms(&self) -> f64 {
        self.longest.iter().map(|s| s.gap_ms).fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: u64 = 1_000_000;

    #[test]
    fn gaps_of_two_periods_or_less_are_no_stalls() {
        let mut log = StallLog::default();
        log.record(5 * P, 2 * P, P);
        log.record(9 * P, P / 2, P);
        assert_eq!(log.count(), 0);
        log.record(30 * P, 20 * P, P);
        assert_eq!(
            log.kept(),
            [StallNs {
                end_ns: 30 * P,
                gap_ns: 20 * P
            }]
        );
    }

    #[test]
    fn a_full_log_keeps_the_longest_and_counts_every_one() {
        let mut log = StallLog::default();
        for k in 0..100u64 {
            // Gaps 3..=102 ms, at increasing times.
            log.record(k * 1_000 * P, (3 + k) * P, P);
        }
        assert_eq!(log.count(), 100);
        let kept = log.kept();
        assert_eq!(kept.len(), STALLS_KEPT);
        assert!(
            kept.iter()
                .all(|s| s.gap_ns >= (103 - STALLS_KEPT as u64) * P)
        );
        assert!(kept.windows(2).all(|w| w[0].end_ns < w[1].end_ns));
        let s = Stalls::of(&log);
        assert_eq!(s.longer_than(0.090), 12, "93..=102 ms: exact");
        assert_eq!(
            s.longer_than(0.010),
            100,
            "every kept one: the count bounds it"
        );
        assert!((s.longest_ms() - 102.0).abs() < 1e-9);
    }

    #[test]
    fn merging_adds_counts_and_keeps_the_longest_of_both() {
        let (mut a, mut b) = (StallLog::default(), StallLog::default());
        a.record(10 * P, 5 * P, P);
        b.record(20 * P, 50 * P, P);
        a.merge(&b);
        assert_eq!(a.count(), 2);
        assert_eq!(Stalls::of(&a).longest_ms(), 50.0);
    }
}
