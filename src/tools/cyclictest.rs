//! Running cyclictest (Debian's rt-tests) with settings matched to the loop, and reading its
//! histogram, so that the loop's lateness can be quoted as a ratio to the kernel's own.

use std::process::Command;

use hdrhistogram::Histogram;

use crate::rt::RtError;
use crate::rt::stats::{HISTOGRAM_MAX_NS, fixed_histogram};

/// A cyclictest run matched to a loop run: same interval, length, priority, CPU, memory lock and
/// cpu_dma_latency setting. One measurement thread (`-t 1`) using `clock_nanosleep(TIMER_ABSTIME)`
/// on CLOCK_MONOTONIC, as the loop does.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CyclictestSettings {
    /// The program to run. Default `cyclictest` (from `PATH`).
    pub program: String,
    /// `-i`: interval in us.
    pub interval_us: u64,
    /// `-l`: number of wake-ups.
    pub loops: u64,
    /// `-p`: SCHED_FIFO priority; `None` runs it as SCHED_OTHER (`--policy=other`).
    pub fifo_priority: Option<i32>,
    /// `-a`: the CPU to pin to; `None` leaves it unpinned.
    pub cpu: Option<usize>,
    /// `-m`: mlockall.
    pub lock_memory: bool,
    /// cyclictest holds `/dev/cpu_dma_latency` at 0 unless given `--laptop`.
    pub hold_dma_latency: bool,
    /// `-h`: histogram range in us; later wake-ups count only as overflows.
    pub histogram_us: u64,
}

impl CyclictestSettings {
    /// The command-line arguments.
    pub fn args(&self) -> Vec<String> {
        let mut args = vec![
            "-q".to_string(),
            "-t".into(),
            "1".into(),
            "-i".into(),
            self.interval_us.to_string(),
            "-l".into(),
            self.loops.to_string(),
            "-h".into(),
            self.histogram_us.to_string(),
        ];
        match self.fifo_priority {
            Some(p) => args.extend(["-p".into(), p.to_string()]),
            None => args.push("--policy=other".into()),
        }
        if let Some(cpu) = self.cpu {
            args.extend(["-a".into(), cpu.to_string()]);
        }
        if self.lock_memory {
            args.push("-m".into());
        }
        if !self.hold_dma_latency {
            args.push("--laptop".into());
        }
        args
    }

    /// Runs cyclictest and parses its histogram.
    pub fn run(&self) -> Result<CyclictestRun, RtError> {
        let output = Command::new(&self.program)
            .args(self.args())
            .output()
            .map_err(|e| {
                RtError::Cyclictest(format!(
                    "cannot run `{}`: {e} (it is in Debian's rt-tests: scripts/rt-tests.sh installs it)",
                    self.program
                ))
            })?;
        if !output.status.success() {
            return Err(RtError::Cyclictest(format!(
                "`{} {}` failed ({}): {}",
                self.program,
                self.args().join(" "),
                output.status,
                String::from_utf8_lossy(&output.stderr).trim()
            )));
        }
        CyclictestRun::parse(&String::from_utf8_lossy(&output.stdout), self.interval_us)
    }
}

/// One cyclictest run, read from its `-h` output.
#[derive(Debug, Clone)]
pub struct CyclictestRun {
    /// Wake-up latency in ns. cyclictest counts whole microseconds (bucket `b` holds
    /// `[b, b+1)` us), so each bucket is recorded at its midpoint; overflows at the reported max.
    pub lateness: Histogram<u64>,
    /// Wake-ups measured (histogram total plus overflows).
    pub samples: u64,
    /// Wake-ups beyond the histogram range.
    pub overflows: u64,
    /// Largest latency reported, in us.
    pub max_us: u64,
    /// Wake-ups at least one interval late: cyclictest's counterpart of the loop's overruns.
    pub late_wakeups: u64,
}

fn header_value(line: &str, key: &str) -> Option<u64> {
    line.strip_prefix(key)?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

impl CyclictestRun {
    /// Parses the output of `cyclictest -q -t 1 -h N`; `interval_us` decides which wake-ups are
    /// late by a period or more.
    pub fn parse(text: &str, interval_us: u64) -> Result<Self, RtError> {
        let bad = |what: String| RtError::Cyclictest(what);
        let mut buckets: Vec<(u64, u64)> = Vec::new();
        let (mut total, mut overflows, mut max_us) = (None, None, None);
        for line in text.lines() {
            if let Some(v) = header_value(line, "# Total:") {
                total = Some(v);
            } else if let Some(v) = header_value(line, "# Histogram Overflows:") {
                overflows = Some(v);
            } else if let Some(v) = header_value(line, "# Max Latencies:") {
                max_us = Some(v);
            } else if !line.starts_with('#') {
                let mut fields = line.split_whitespace();
                if let (Some(bucket), Some(count), None) =
                    (fields.next(), fields.next(), fields.next())
                {
                    match (bucket.parse::<u64>(), count.parse::<u64>()) {
                        (Ok(b), Ok(c)) => buckets.push((b, c)),
                        _ => return Err(bad(format!("unexpected histogram line {line:?}"))),
                    }
                }
            }
        }
        let (Some(total), Some(overflows), Some(max_us)) = (total, overflows, max_us) else {
            return Err(bad(
                "no histogram summary (# Total / # Histogram Overflows / # Max Latencies) in the output"
                    .into(),
            ));
        };
        let counted: u64 = buckets.iter().map(|b| b.1).sum();
        if counted != total {
            return Err(bad(format!(
                "histogram holds {counted} wake-ups but # Total says {total}"
            )));
        }
        let histogram_top = buckets.iter().map(|b| b.0).max().unwrap_or(0);
        if overflows > 0 && histogram_top < interval_us {
            return Err(bad(format!(
                "the histogram ({histogram_top} us) is shorter than the interval ({interval_us} us): \
                 overflows cannot be classed"
            )));
        }
        let mut lateness =
            fixed_histogram(HISTOGRAM_MAX_NS.max((max_us.max(histogram_top) + 1) * 1_000))?;
        for &(bucket, count) in &buckets {
            if count > 0 {
                lateness.saturating_record_n(bucket * 1_000 + 500, count);
            }
        }
        if overflows > 0 {
            lateness.saturating_record_n(max_us * 1_000, overflows);
        }
        let late_wakeups = buckets
            .iter()
            .filter(|b| b.0 >= interval_us)
            .map(|b| b.1)
            .sum::<u64>()
            + overflows;
        Ok(Self {
            lateness,
            samples: total + overflows,
            overflows,
            max_us,
            late_wakeups,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rt::Percentiles;

    fn sample_output() -> String {
        let mut text = String::from("# /dev/cpu_dma_latency set to 0us\n# Histogram\n");
        let counts = [(20u64, 50u64), (21, 30), (40, 15), (1_200, 3)];
        for b in 0..2_000u64 {
            let c = counts.iter().find(|x| x.0 == b).map_or(0, |x| x.1);
            text.push_str(&format!("{b:06} {c:06}\n"));
        }
        text.push_str(
            "# Total: 000000098\n# Min Latencies: 00020\n# Avg Latencies: 00058\n\
             # Max Latencies: 06170\n# Histogram Overflows: 00002\n\
             # Histogram Overflow at cycle number:\n# Thread 0: 00011 00077\n",
        );
        text
    }

    #[test]
    fn parses_buckets_overflows_and_late_wakeups() {
        let run = CyclictestRun::parse(&sample_output(), 1_000).unwrap();
        assert_eq!((run.samples, run.overflows, run.max_us), (100, 2, 6_170));
        assert_eq!(
            run.late_wakeups, 5,
            "3 in the 1200 us bucket and 2 overflows"
        );
        let p = Percentiles::of(&run.lateness);
        assert!((p.p50 - 20.5).abs() < 0.05, "p50 {}", p.p50);
        assert!((p.max - 6_170.0).abs() < 10.0, "max {}", p.max);
        assert_eq!(run.lateness.len(), 100);
    }

    #[test]
    fn rejects_truncated_or_inconsistent_output() {
        let text = sample_output();
        let cut = &text[..text.find("# Total").unwrap()];
        assert!(CyclictestRun::parse(cut, 1_000).is_err());
        let wrong_total = text.replace("# Total: 000000098", "# Total: 000000097");
        assert!(CyclictestRun::parse(&wrong_total, 1_000).is_err());
        let garbage = text.replace("000021 000030", "000021 0000x0");
        assert!(CyclictestRun::parse(&garbage, 1_000).is_err());
    }

    #[test]
    fn arguments_match_the_settings() {
        let mut s = CyclictestSettings {
            program: "cyclictest".into(),
            interval_us: 1_000,
            loops: 5_000,
            fifo_priority: Some(80),
            cpu: Some(1),
            lock_memory: true,
            hold_dma_latency: true,
            histogram_us: 20_000,
        };
        assert_eq!(
            s.args().join(" "),
            "-q -t 1 -i 1000 -l 5000 -h 20000 -p 80 -a 1 -m"
        );
        s.fifo_priority = None;
        s.cpu = None;
        s.lock_memory = false;
        s.hold_dma_latency = false;
        assert_eq!(
            s.args().join(" "),
            "-q -t 1 -i 1000 -l 5000 -h 20000 --policy=other --laptop"
        );
    }
}
