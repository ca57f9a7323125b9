//! Injectable monotonic clocks: the real one on CLOCK_MONOTONIC, a manual one for tests and
//! lockstep runs.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use nix::errno::Errno;
use nix::sys::time::TimeSpec;
use nix::time::{ClockId, ClockNanosleepFlags, clock_gettime, clock_nanosleep};

/// A monotonic time source that can also wait for an absolute deadline.
///
/// Times are nanoseconds since an arbitrary fixed origin. The loop only ever sleeps *until* an
/// absolute deadline, so that the error of one wake-up does not carry into the next.
pub trait Clock: Send {
    /// The current time in nanoseconds; never decreases.
    fn now_ns(&self) -> u64;
    /// Returns once [`Clock::now_ns`] has reached `deadline_ns` (at once if it already has).
    fn sleep_until(&self, deadline_ns: u64);
}

/// CLOCK_MONOTONIC, waited on with `clock_nanosleep(TIMER_ABSTIME)`.
///
/// With a spin margin it sleeps until `deadline - margin` and then polls the clock until the
/// deadline: this trades CPU time for wake-up lateness, and only helps when the margin is at least
/// as large as the kernel's usual wake-up lateness (cyclictest's p99 on the same machine).
#[derive(Debug, Clone, Copy, Default)]
pub struct MonotonicClock {
    spin_margin_ns: u64,
}

impl MonotonicClock {
    /// A clock that sleeps all the way to each deadline.
    pub fn new() -> Self {
        Self::default()
    }

    /// A clock that sleeps until `margin_ns` before each deadline, then spins.
    pub fn with_spin_margin(margin_ns: u64) -> Self {
        Self {
            spin_margin_ns: margin_ns,
        }
    }

    /// The spin margin in nanoseconds (0: no spinning).
    pub fn spin_margin_ns(&self) -> u64 {
        self.spin_margin_ns
    }
}

const NS_PER_S: u64 = 1_000_000_000;

impl Clock for MonotonicClock {
    fn now_ns(&self) -> u64 {
        // CLOCK_MONOTONIC always exists on Linux, so the call cannot fail.
        let ts = clock_gettime(ClockId::CLOCK_MONOTONIC).unwrap_or(TimeSpec::new(0, 0));
        ts.tv_sec() as u64 * NS_PER_S + ts.tv_nsec() as u64
    }

    fn sleep_until(&self, deadline_ns: u64) {
        let wake_ns = deadline_ns.saturating_sub(self.spin_margin_ns);
        let ts = TimeSpec::new(
            (wake_ns / NS_PER_S) as libc::time_t,
            (wake_ns % NS_PER_S) as libc::c_long,
        );
        // An absolute sleep interrupted by a signal is simply restarted; any other error (only
        // EINVAL for a malformed timespec, which cannot be built above) returns.
        while let Err(Errno::EINTR) = clock_nanosleep(
            ClockId::CLOCK_MONOTONIC,
            ClockNanosleepFlags::TIMER_ABSTIME,
            &ts,
        ) {}
        if self.spin_margin_ns > 0 {
            while self.now_ns() < deadline_ns {
                std::hint::spin_loop();
            }
        }
    }
}

#[derive(Debug, Default)]
struct ManualState {
    now_ns: AtomicU64,
    next_wake_delay_ns: AtomicU64,
}

/// A clock that moves only when told to: sleeping jumps straight to the deadline.
///
/// Clones share one time, so a test (or a tick handler) can keep a handle, advance time to
/// simulate a long step, or delay the next wake-up to simulate a late kernel.
#[derive(Debug, Clone, Default)]
pub struct ManualClock {
    state: Arc<ManualState>,
}

impl ManualClock {
    /// A manual clock reading `start_ns`.
    pub fn new(start_ns: u64) -> Self {
        let clock = Self::default();
        clock.state.now_ns.store(start_ns, Ordering::SeqCst);
        clock
    }

    /// Moves time forward by `ns`, as a step that takes that long would.
    pub fn advance(&self, ns: u64) {
        self.state.now_ns.fetch_add(ns, Ordering::SeqCst);
    }

    /// Makes the next [`Clock::sleep_until`] return `ns` after its deadline, as a late wake-up.
    pub fn delay_next_wake(&self, ns: u64) {
        self.state.next_wake_delay_ns.store(ns, Ordering::SeqCst);
    }
}

impl Clock for ManualClock {
    fn now_ns(&self) -> u64 {
        self.state.now_ns.load(Ordering::SeqCst)
    }

    fn sleep_until(&self, deadline_ns: u64) {
        let delay = self.state.next_wake_delay_ns.swap(0, Ordering::SeqCst);
        self.state.now_ns.fetch_max(deadline_ns, Ordering::SeqCst);
        self.state.now_ns.fetch_add(delay, Ordering::SeqCst);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn manual_clock_sleeps_to_the_deadline_and_never_back() {
        let clock = ManualClock::new(1_000);
        clock.sleep_until(5_000);
        assert_eq!(clock.now_ns(), 5_000);
        clock.sleep_until(2_000);
        assert_eq!(
            clock.now_ns(),
            5_000,
            "a past deadline must not move time back"
        );
        clock.delay_next_wake(300);
        clock.sleep_until(6_000);
        assert_eq!(clock.now_ns(), 6_300);
        clock.sleep_until(7_000);
        assert_eq!(clock.now_ns(), 7_000, "the injected delay applies once");
    }

    #[test]
    fn monotonic_clock_never_wakes_before_the_deadline() {
        for clock in [
            MonotonicClock::new(),
            MonotonicClock::with_spin_margin(50_000),
        ] {
            let start = clock.now_ns();
            for k in 1..=20 {
                let deadline = start + k * 200_000;
                clock.sleep_until(deadline);
                assert!(clock.now_ns() >= deadline, "woke early at step {k}");
            }
        }
    }
}
