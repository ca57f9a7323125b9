//! Arrival times on the loop's clock.
//!
//! The kernel stamps a received datagram or CAN frame on `CLOCK_REALTIME` (`SO_TIMESTAMPNS`);
//! the real-time loop runs on `CLOCK_MONOTONIC` (`rt::MonotonicClock`). [`ArrivalClock`]
//! converts one to the other with an offset (realtime − monotonic) measured when the transport
//! is opened and again at most once a second while frames come in: each measurement reads the
//! monotonic clock, the realtime clock and the monotonic clock again, three times, and keeps the
//! pair with the smallest gap (error at most half that gap, well under a microsecond with the
//! vDSO). A converted time is never later than the moment it was read; one more than a second
//! older than that (the realtime clock was stepped since the last measurement) triggers a new
//! measurement at once. Frames without a kernel timestamp are timed when they are read.
//!
//! No allocation, no system call beyond `clock_gettime` (vDSO).

use std::time::{SystemTime, UNIX_EPOCH};

use nix::sys::time::TimeSpec;
use nix::time::{ClockId, clock_gettime};

const NS_PER_S: u64 = 1_000_000_000;
/// How often the offset is measured again while frames arrive.
const REFRESH_NS: u64 = NS_PER_S;

fn ns_of(ts: TimeSpec) -> u64 {
    (ts.tv_sec().max(0) as u64)
        .saturating_mul(NS_PER_S)
        .saturating_add(ts.tv_nsec().clamp(0, 999_999_999) as u64)
}

/// `CLOCK_MONOTONIC` now, ns: the clock of the real-time loop (`rt::MonotonicClock`).
pub fn monotonic_ns() -> u64 {
    // CLOCK_MONOTONIC always exists on Linux; 0 on the impossible error keeps the loop going.
    clock_gettime(ClockId::CLOCK_MONOTONIC).map_or(0, ns_of)
}

fn realtime_ns() -> i128 {
    clock_gettime(ClockId::CLOCK_REALTIME).map_or(0, |t| i128::from(ns_of(t)))
}

/// Converts kernel receive timestamps (`CLOCK_REALTIME`) to `CLOCK_MONOTONIC` ns.
#[derive(Debug, Clone, Copy)]
pub struct ArrivalClock {
    /// Realtime minus monotonic, ns.
    offset_ns: i128,
    /// When the offset was measured, monotonic ns.
    measured_at_ns: u64,
}

impl Default for ArrivalClock {
    fn default() -> Self {
        Self::new()
    }
}

impl ArrivalClock {
    /// Measures the offset now.
    pub fn new() -> Self {
        let mut c = Self {
            offset_ns: 0,
            measured_at_ns: 0,
        };
        c.measure();
        c
    }

    /// The offset realtime − monotonic, ns, as last measured.
    pub fn offset_ns(&self) -> i128 {
        self.offset_ns
    }

    fn measure(&mut self) {
        let mut best: Option<(u64, i128, u64)> = None;
        for _ in 0..3 {
            let a = monotonic_ns();
            let r = realtime_ns();
            let b = monotonic_ns();
            let gap = b.saturating_sub(a);
            if best.is_none_or(|(g, _, _)| gap < g) {
                best = Some((gap, r - i128::from(a + gap / 2), b));
            }
        }
        if let Some((_, offset, at)) = best {
            self.offset_ns = offset;
            self.measured_at_ns = at;
        }
    }

    /// The arrival time on `CLOCK_MONOTONIC` of an item read now whose kernel timestamp (on
    /// `CLOCK_REALTIME`) is `stamp`, or the read time if it has none.
    pub fn arrival_ns(&mut self, stamp: Option<SystemTime>) -> u64 {
        let now = monotonic_ns();
        let Some(stamp) = stamp else {
            return now;
        };
        let real = match stamp.duration_since(UNIX_EPOCH) {
            Ok(d) => d.as_nanos() as i128,
            Err(_) => return now,
        };
        if now.saturating_sub(self.measured_at_ns) > REFRESH_NS {
            self.measure();
        }
        let mut arrival = self.convert(real, now);
        if now - arrival > NS_PER_S {
            // Over a second old: maybe the realtime clock was stepped. Measure again; what is
            // still that old after it really waited that long.
            self.measure();
            arrival = self.convert(real, now);
        }
        arrival
    }

    fn convert(&self, real: i128, now: u64) -> u64 {
        (real - self.offset_ns).clamp(0, i128::from(now)) as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fresh_stamp_converts_to_about_now() {
        let mut c = ArrivalClock::new();
        let before = monotonic_ns();
        let a = c.arrival_ns(Some(SystemTime::now()));
        let after = monotonic_ns();
        // Within 1 ms either side (the offset's error is far smaller; this is a shared machine).
        assert!(
            a + 1_000_000 >= before && a <= after,
            "{before} {a} {after}"
        );
        // 5 ms old.
        let old = SystemTime::now() - std::time::Duration::from_millis(5);
        let a = c.arrival_ns(Some(old));
        let now = monotonic_ns();
        let age = now - a;
        assert!((4_000_000..7_000_000).contains(&age), "{age}");
        // None: the read time. A stamp in the future: clamped to the read time.
        let r = c.arrival_ns(None);
        assert!(r >= now);
        let future = SystemTime::now() + std::time::Duration::from_secs(3);
        assert!(c.arrival_ns(Some(future)) <= monotonic_ns());
        // Before the epoch or absurdly old: no panic, not after now.
        assert!(c.arrival_ns(Some(UNIX_EPOCH)) <= monotonic_ns());
    }
}
