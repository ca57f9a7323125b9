//! The release grid `t0 + k * period`, the overrun and skip rule, and publish-schedule helpers.
//!
//! The policy itself is described in the [module docs](super).

use super::RtError;

/// What the loop knows about one executed tick, handed to the tick handler.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TickInfo {
    /// Ticks executed before this one (0, 1, 2, ... without gaps): model time is
    /// `index * period_ns`.
    pub index: u64,
    /// The release this tick belongs to on the wall-clock grid; jumps over skipped releases.
    pub release: u64,
    /// The absolute deadline (release time) of this tick, in clock nanoseconds.
    pub deadline_ns: u64,
    /// When the loop woke for this tick, in clock nanoseconds.
    pub wake_ns: u64,
    /// Release lateness: `wake_ns - deadline_ns`.
    pub lateness_ns: u64,
    /// The nominal period in nanoseconds.
    pub period_ns: u64,
    /// Releases after this one whose deadline had already passed when this tick woke; they are
    /// not run, and the next tick's `release` is `release + 1 + skipped`.
    pub skipped: u64,
}

impl TickInfo {
    /// Whether this tick woke more than one period late (and so skipped releases).
    pub fn overrun(&self) -> bool {
        self.skipped > 0
    }

    /// Model time at the start of this tick: `index * period`.
    pub fn model_time_ns(&self) -> u64 {
        self.index * self.period_ns
    }

    /// Wall time of this tick's release since the first release: `release * period`.
    pub fn release_time_ns(&self) -> u64 {
        self.release * self.period_ns
    }
}

/// Absolute deadlines `t0 + k * period` and the bookkeeping of which release runs next.
#[derive(Debug, Clone)]
pub struct Schedule {
    t0_ns: u64,
    period_ns: u64,
    next_release: u64,
    executed: u64,
}

impl Schedule {
    /// A schedule whose release 0 is at `t0_ns`.
    pub fn new(t0_ns: u64, period_ns: u64) -> Result<Self, RtError> {
        if period_ns == 0 {
            return Err(RtError::ZeroPeriod);
        }
        Ok(Self {
            t0_ns,
            period_ns,
            next_release: 0,
            executed: 0,
        })
    }

    /// The nominal period in nanoseconds.
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// The deadline of release `release`.
    pub fn deadline_ns(&self, release: u64) -> u64 {
        self.t0_ns
            .saturating_add(release.saturating_mul(self.period_ns))
    }

    /// The release the loop waits for next.
    pub fn next_release(&self) -> u64 {
        self.next_release
    }

    /// The deadline of the release the loop waits for next.
    pub fn next_deadline_ns(&self) -> u64 {
        self.deadline_ns(self.next_release)
    }

    /// Accounts for a wake-up at `wake_ns` for the next release and moves past it, skipping every
    /// later release whose deadline is already behind `wake_ns`.
    pub fn on_wake(&mut self, wake_ns: u64) -> TickInfo {
        let release = self.next_release;
        let deadline_ns = self.deadline_ns(release);
        let lateness_ns = wake_ns.saturating_sub(deadline_ns);
        // Releases k+j with deadline + j*period strictly before the wake-up have been missed:
        // j < lateness/period, i.e. j <= (lateness - 1) / period.
        let skipped = if lateness_ns > self.period_ns {
            (lateness_ns - 1) / self.period_ns
        } else {
            0
        };
        let tick = TickInfo {
            index: self.executed,
            release,
            deadline_ns,
            wake_ns,
            lateness_ns,
            period_ns: self.period_ns,
            skipped,
        };
        self.next_release = release + 1 + skipped;
        self.executed += 1;
        tick
    }
}

/// Whether a message sent every `period_ticks` ticks with phase `offset` is due at tick `tick`.
///
/// A period of 0 is never due.
pub fn is_due(tick: u64, period_ticks: u64, offset: u64) -> bool {
    period_ticks != 0 && tick % period_ticks == offset % period_ticks
}

/// Whether such a message fell due at any tick in `(after, upto]`.
///
/// Use it with consecutive executed releases (`previous.release`, `current.release`) so that a
/// message whose due release was skipped is still sent on the next executed tick.
pub fn due_between(after: u64, upto: u64, period_ticks: u64, offset: u64) -> bool {
    if period_ticks == 0 || upto <= after {
        return false;
    }
    let phase = offset % period_ticks;
    let due_up_to = |t: u64| {
        if t < phase {
            0
        } else {
            (t - phase) / period_ticks + 1
        }
    };
    due_up_to(upto) > due_up_to(after)
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: u64 = 1_000_000;

    #[test]
    fn on_time_wake_ups_follow_the_grid() {
        let mut s = Schedule::new(10 * P, P).unwrap();
        for k in 0..5 {
            let wake = s.next_deadline_ns() + 20_000;
            let t = s.on_wake(wake);
            assert_eq!((t.index, t.release, t.skipped), (k, k, 0));
            assert_eq!(t.deadline_ns, 10 * P + k * P);
            assert_eq!(t.lateness_ns, 20_000);
            assert!(!t.overrun());
        }
    }

    #[test]
    fn a_tick_two_and_a_half_periods_late_skips_two_releases() {
        let mut s = Schedule::new(0, P).unwrap();
        s.on_wake(0);
        let late = s.on_wake(P + 5 * P / 2);
        assert_eq!(late.release, 1);
        assert_eq!(late.lateness_ns, 5 * P / 2);
        assert!(late.overrun());
        assert_eq!(late.skipped, 2);
        assert_eq!(s.next_release(), 4, "releases 2 and 3 are skipped");
        assert_eq!(
            s.next_deadline_ns(),
            4 * P,
            "the next deadline stays on the grid"
        );
        let next = s.on_wake(4 * P);
        assert_eq!((next.index, next.release, next.lateness_ns), (2, 4, 0));
    }

    #[test]
    fn exactly_one_period_late_is_not_an_overrun() {
        let mut s = Schedule::new(0, P).unwrap();
        let t = s.on_wake(P);
        assert!(!t.overrun());
        assert_eq!(s.next_release(), 1, "release 1 is due now and still runs");
        let t = Schedule::new(0, P).unwrap().on_wake(P + 1);
        assert_eq!(t.skipped, 1);
    }

    #[test]
    fn zero_period_is_rejected() {
        assert!(matches!(Schedule::new(0, 0), Err(RtError::ZeroPeriod)));
    }

    #[test]
    fn is_due_follows_period_and_offset() {
        let due: Vec<u64> = (0..25).filter(|&t| is_due(t, 10, 3)).collect();
        assert_eq!(due, vec![3, 13, 23]);
        assert!((0..5).all(|t| is_due(t, 1, 0)));
        assert!(!(0..5).any(|t| is_due(t, 0, 0)));
        assert!(is_due(13, 10, 23), "the offset is taken modulo the period");
    }

    #[test]
    fn due_between_catches_a_skipped_due_tick() {
        // Due at 3, 13, 23; ticks 12..=14 skipped: the jump 11 -> 15 still sends.
        assert!(due_between(11, 15, 10, 3));
        assert!(!due_between(13, 22, 10, 3));
        assert!(due_between(13, 23, 10, 3));
        assert!(due_between(0, 3, 10, 3) && !due_between(3, 3, 10, 3));
        for t in 0..40 {
            assert_eq!(due_between(t, t + 1, 10, 3), is_due(t + 1, 10, 3));
        }
    }
}
