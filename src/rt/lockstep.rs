//! Lockstep: the same runner on a manual clock, so ticks run back to back without sleeping and
//! every tick sees exactly the same [`super::TickInfo`] on every run.

use super::{LoopConfig, ManualClock, RtError, Runner};

/// A runner on a [`ManualClock`] starting at 0 with release 0 at 0: each tick's wake-up is its
/// deadline (lateness 0) unless a test injects lateness through [`Runner::clock`].
pub fn lockstep_runner(config: &LoopConfig) -> Result<Runner<ManualClock>, RtError> {
    Runner::starting_at(ManualClock::new(0), config, 0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rt::{Flow, LogSink, TickInfo};
    use std::sync::atomic::AtomicBool;

    /// A toy stepped system standing in for the model: its bits depend on every tick.
    fn run_once(ticks: u64) -> Vec<(TickInfo, u64)> {
        let config = LoopConfig {
            releases: Some(ticks),
            ..LoopConfig::default()
        };
        let mut runner = lockstep_runner(&config).unwrap();
        let mut state = 0.1f64;
        let mut out = Vec::new();
        let mut handler = |t: &TickInfo, _: &mut LogSink<()>| {
            let dt = t.period_ns as f64 * 1e-9;
            state += dt * (3.7 * state * (1.0 - state)).sin();
            out.push((*t, state.to_bits()));
            Flow::Continue
        };
        runner.run(&mut handler, &mut LogSink::none(), &AtomicBool::new(false));
        out
    }

    #[test]
    fn lockstep_runs_are_bit_identical_and_on_the_grid() {
        let a = run_once(2_000);
        let b = run_once(2_000);
        assert_eq!(a.len(), 2_000);
        assert_eq!(a, b);
        assert!(
            a.iter()
                .all(|(t, _)| t.lateness_ns == 0 && t.wake_ns == t.deadline_ns)
        );
        assert!(
            a.iter()
                .all(|(t, _)| t.release == t.index && t.model_time_ns() == t.release_time_ns())
        );
    }

    #[test]
    fn lockstep_does_not_sleep() {
        // 20 s of simulated time at 1 kHz: a loop that slept would take at least that long.
        let start = std::time::Instant::now();
        assert_eq!(run_once(20_000).len(), 20_000);
        assert!(
            start.elapsed().as_secs_f64() < 20.0,
            "lockstep must not wait for wall time"
        );
    }
}
