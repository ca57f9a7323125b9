//! The release grid `t0 + k * period`, the overrun policies (catch up or skip), and
//! publish-schedule helpers.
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
    /// Releases after this one that will not be run: the next tick's `release` is
    /// `release + 1 + skipped`. Under [`OverrunPolicy::Skip`] every release whose deadline had
    /// already passed when this tick woke; under [`OverrunPolicy::CatchUp`] only those beyond the
    /// bound, and then [`TickInfo::reanchored`] is set.
    pub skipped: u64,
    /// This tick runs a release that was already overdue when the previous tick woke: it was
    /// started back to back with the previous one, without sleeping, to catch up with wall time.
    pub catch_up: bool,
    /// Overdue releases after this one that will be run back to back (catch-up ticks to come).
    pub backlog: u64,
    /// The tick woke later than it could catch up ([`OverrunPolicy::CatchUp`] bound): releases
    /// were skipped and model time now lags wall time for good.
    pub reanchored: bool,
    /// Whether this tick overran: it woke more than one period late, and, if it is itself a
    /// catch-up tick, later than the backlog it was part of (the loop fell further behind).
    pub overrun: bool,
}

impl TickInfo {
    /// A tick that woke exactly at its release `at_ns` on a grid of `period_ns` from 0, with
    /// nothing skipped or due behind it: what a lockstep loop or a test hands a handler.
    pub fn on_time(at_ns: u64, period_ns: u64) -> Self {
        let index = at_ns / period_ns.max(1);
        Self {
            index,
            release: index,
            deadline_ns: at_ns,
            wake_ns: at_ns,
            lateness_ns: 0,
            period_ns,
            skipped: 0,
            catch_up: false,
            backlog: 0,
            reanchored: false,
            overrun: false,
        }
    }

    /// Whether this tick woke more than one period late without being a catch-up tick already
    /// accounted for (see the field [`TickInfo::overrun`]).
    pub fn overrun(&self) -> bool {
        self.overrun
    }

    /// Wall time of the wake-up since release 0, ns.
    pub fn wall_time_ns(&self) -> u64 {
        let t0 = self
            .deadline_ns
            .saturating_sub(self.release.saturating_mul(self.period_ns));
        self.wake_ns.saturating_sub(t0)
    }

    /// Model time lag at the wake-up: wall time since release 0 minus model time, ns.
    pub fn model_lag_ns(&self) -> u64 {
        self.wall_time_ns().saturating_sub(self.model_time_ns())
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

/// What the loop does with releases it woke too late for (see the [module docs](super)).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OverrunPolicy {
    /// Run the missed releases back to back, each a normal tick, so that model time keeps up
    /// with wall time; when more than `max_ticks` are overdue at one wake-up, skip the oldest
    /// of them so that only `max_ticks` are caught up (a re-anchoring).
    CatchUp {
        /// Most overdue releases run back to back after one wake-up.
        max_ticks: u64,
    },
    /// Skip every release whose deadline has passed and wait for the next one (cyclictest's
    /// rule); model time falls behind wall time by the skipped releases.
    Skip,
}

impl OverrunPolicy {
    /// Catch up at most `max_ns` of missed releases of `period_ns` each (rounded down).
    pub fn catch_up_for(max_ns: u64, period_ns: u64) -> Self {
        Self::CatchUp {
            max_ticks: max_ns.checked_div(period_ns).unwrap_or(0),
        }
    }
}

/// Absolute deadlines `t0 + k * period` and the bookkeeping of which release runs next.
#[derive(Debug, Clone)]
pub struct Schedule {
    t0_ns: u64,
    period_ns: u64,
    policy: OverrunPolicy,
    next_release: u64,
    executed: u64,
    /// Overdue releases still to be run back to back.
    backlog: u64,
}

impl Schedule {
    /// A schedule whose release 0 is at `t0_ns`, skipping missed releases.
    pub fn new(t0_ns: u64, period_ns: u64) -> Result<Self, RtError> {
        Self::with_policy(t0_ns, period_ns, OverrunPolicy::Skip)
    }

    /// A schedule whose release 0 is at `t0_ns`, with `policy` for missed releases.
    pub fn with_policy(t0_ns: u64, period_ns: u64, policy: OverrunPolicy) -> Result<Self, RtError> {
        if period_ns == 0 {
            return Err(RtError::ZeroPeriod);
        }
        Ok(Self {
            t0_ns,
            period_ns,
            policy,
            next_release: 0,
            executed: 0,
            backlog: 0,
        })
    }

    /// The overrun policy.
    pub fn policy(&self) -> OverrunPolicy {
        self.policy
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

    /// Accounts for a wake-up at `wake_ns` for the next release and moves past it. Every later
    /// release whose deadline is already behind `wake_ns` is overdue: the policy decides which of
    /// them are run back to back and which are skipped.
    pub fn on_wake(&mut self, wake_ns: u64) -> TickInfo {
        let release = self.next_release;
        let deadline_ns = self.deadline_ns(release);
        let lateness_ns = wake_ns.saturating_sub(deadline_ns);
        // Releases k+j with deadline + j*period strictly before the wake-up are overdue:
        // j < lateness/period, i.e. j <= (lateness - 1) / period.
        let overdue = if lateness_ns > self.period_ns {
            (lateness_ns - 1) / self.period_ns
        } else {
            0
        };
        let catch_up = self.backlog > 0;
        // A catch-up tick that runs on time for its place in the backlog leaves one release
        // fewer overdue; any more means the loop fell further behind.
        let overrun = overdue > 0 && overdue >= self.backlog;
        let (skipped, backlog, reanchored) = match self.policy {
            OverrunPolicy::Skip => (overdue, 0, false),
            OverrunPolicy::CatchUp { max_ticks } if overdue > max_ticks => {
                (overdue - max_ticks, max_ticks, true)
            }
            OverrunPolicy::CatchUp { .. } => (0, overdue, false),
        };
        let tick = TickInfo {
            index: self.executed,
            release,
            deadline_ns,
            wake_ns,
            lateness_ns,
            period_ns: self.period_ns,
            skipped,
            catch_up,
            backlog,
            reanchored,
            overrun,
        };
        self.next_release = release + 1 + skipped;
        self.backlog = backlog;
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
