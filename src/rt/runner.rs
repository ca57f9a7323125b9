//! The generic loop: wait for the release, call the tick handler, record the timing.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;

use super::stats::HISTOGRAM_MAX_NS;
use super::{
    Clock, LogSink, LoopStats, OverrunPolicy, RtError, RtOptions, Schedule, SetupReport, TickInfo,
    apply_rt_setup,
};

/// Whether the loop goes on after a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Run the next tick.
    Continue,
    /// Stop after this tick.
    Stop,
}

/// The work done on every tick: read inputs, step the model, write outputs, queue log records.
///
/// It runs on the loop thread, so it must not allocate, block or format text; log records go to
/// `log`, which never blocks. Closures `FnMut(&TickInfo, &mut LogSink<R>) -> Flow` implement it.
pub trait TickHandler<R> {
    /// Does one tick's work.
    fn tick(&mut self, tick: &TickInfo, log: &mut LogSink<R>) -> Flow;
}

impl<R, F> TickHandler<R> for F
where
    F: FnMut(&TickInfo, &mut LogSink<R>) -> Flow,
{
    fn tick(&mut self, tick: &TickInfo, log: &mut LogSink<R>) -> Flow {
        self(tick, log)
    }
}

/// How the loop runs. Plain data; see each field for its default.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LoopConfig {
    /// Nominal period in ns. Default 1 ms (1 kHz).
    pub period_ns: u64,
    /// Stop before release number `releases`, i.e. after `releases * period` of wall time;
    /// `None` runs until stopped. Default `None`.
    pub releases: Option<u64>,
    /// Largest value the timing histograms track, in ns; larger ones are clamped. Default 10 s.
    pub histogram_max_ns: u64,
    /// Time from creating the runner to release 0, in ns. Default 1 ms.
    pub start_delay_ns: u64,
    /// What to do with releases the loop woke too late for. Default: catch up at most 50 ms
    /// ([`OverrunPolicy::CatchUp`] with 50 ticks at 1 kHz).
    pub overrun: OverrunPolicy,
    /// Puts the releases on the grid `phase_anchor_ns + k * period_ns` of the clock: release 0 is
    /// the first grid point at least `start_delay_ns` from now. Two loops in one process given
    /// anchors half a period apart run half a period apart. Default `None`: release 0 is
    /// `start_delay_ns` from now.
    pub phase_anchor_ns: Option<u64>,
}

impl Default for LoopConfig {
    fn default() -> Self {
        Self {
            period_ns: 1_000_000,
            releases: None,
            histogram_max_ns: HISTOGRAM_MAX_NS,
            start_delay_ns: 1_000_000,
            overrun: OverrunPolicy::catch_up_for(50_000_000, 1_000_000),
            phase_anchor_ns: None,
        }
    }
}

/// Why the loop stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// The configured number of releases has passed.
    Releases,
    /// The stop flag was set (e.g. by Ctrl-C).
    StopFlag,
    /// The handler returned [`Flow::Stop`].
    Handler,
}

/// The loop: a clock, the release schedule, and the timing statistics (allocated on creation,
/// before the first tick).
#[derive(Debug)]
pub struct Runner<C> {
    clock: C,
    schedule: Schedule,
    stats: LoopStats,
    previous_wake_ns: Option<u64>,
    releases: Option<u64>,
}

impl<C: Clock> Runner<C> {
    /// A runner whose release 0 is `config.start_delay_ns` from now, or the first point of the
    /// phase grid after that (see [`LoopConfig::phase_anchor_ns`]).
    pub fn new(clock: C, config: &LoopConfig) -> Result<Self, RtError> {
        let earliest = clock.now_ns().saturating_add(config.start_delay_ns);
        let t0 = match config.phase_anchor_ns {
            Some(anchor) => first_on_grid(anchor, config.period_ns, earliest),
            None => earliest,
        };
        Self::starting_at(clock, config, t0)
    }

    /// A runner whose release 0 is at `t0_ns` on `clock`.
    pub fn starting_at(clock: C, config: &LoopConfig, t0_ns: u64) -> Result<Self, RtError> {
        Ok(Self {
            clock,
            schedule: Schedule::with_policy(t0_ns, config.period_ns, config.overrun)?,
            stats: LoopStats::new(config.histogram_max_ns)?,
            previous_wake_ns: None,
            releases: config.releases,
        })
    }

    /// Waits for the next release, runs `handler` once and records the tick.
    pub fn tick<R, H: TickHandler<R>>(&mut self, handler: &mut H, log: &mut LogSink<R>) -> Flow {
        self.clock.sleep_until(self.schedule.next_deadline_ns());
        let wake_ns = self.clock.now_ns();
        let tick = self.schedule.on_wake(wake_ns);
        let flow = handler.tick(&tick, log);
        let end_ns = self.clock.now_ns();
        self.stats.record(&tick, self.previous_wake_ns, end_ns);
        self.previous_wake_ns = Some(wake_ns);
        flow
    }

    /// Runs ticks until the release limit, the stop flag or the handler ends it. The flag is read
    /// between ticks, so a stop always falls on a tick boundary.
    pub fn run<R, H: TickHandler<R>>(
        &mut self,
        handler: &mut H,
        log: &mut LogSink<R>,
        stop: &AtomicBool,
    ) -> StopReason {
        loop {
            if stop.load(Ordering::Acquire) {
                return StopReason::StopFlag;
            }
            if self
                .releases
                .is_some_and(|limit| self.schedule.next_release() >= limit)
            {
                return StopReason::Releases;
            }
            if self.tick(handler, log) == Flow::Stop {
                return StopReason::Handler;
            }
        }
    }

    /// The timing so far.
    pub fn stats(&self) -> &LoopStats {
        &self.stats
    }

    /// The schedule (next release, deadlines).
    pub fn schedule(&self) -> &Schedule {
        &self.schedule
    }

    /// The clock the loop runs on.
    pub fn clock(&self) -> &C {
        &self.clock
    }

    /// Ends the runner, keeping its statistics.
    pub fn into_stats(self) -> LoopStats {
        self.stats
    }
}

/// The first time `anchor + k * period` (k any integer) at or after `earliest`.
fn first_on_grid(anchor: u64, period: u64, earliest: u64) -> u64 {
    if period == 0 {
        return earliest;
    }
    let phase = anchor % period;
    let base = earliest - earliest % period + phase;
    if base >= earliest {
        base
    } else {
        base + period
    }
}

/// What a loop thread hands back when it ends.
#[derive(Debug)]
pub struct LoopOutcome<H> {
    /// The handler, with whatever state it accumulated.
    pub handler: H,
    /// Timing of the run.
    pub stats: LoopStats,
    /// Why it stopped.
    pub stop: StopReason,
    /// Log records the channel accepted.
    pub log_sent: u64,
    /// Log records dropped because the channel was full.
    pub log_dropped: u64,
}

/// The loop thread, to be joined for its [`LoopOutcome`].
pub type LoopJoin<H> = JoinHandle<Result<LoopOutcome<H>, RtError>>;

/// Starts the loop on a dedicated thread: real-time set-up (see [`RtOptions`]), then
/// [`Runner::run`]. Returns once the set-up is done, with its report, so that the caller can print
/// it while the loop runs. The log sink is dropped when the loop ends, which lets the logging
/// thread drain and finish.
pub fn spawn_loop<C, H, R>(
    options: RtOptions,
    clock: C,
    config: LoopConfig,
    mut handler: H,
    mut log: LogSink<R>,
    stop: Arc<AtomicBool>,
) -> Result<(SetupReport, LoopJoin<H>), RtError>
where
    C: Clock + 'static,
    H: TickHandler<R> + Send + 'static,
    R: Send + 'static,
{
    let (setup_tx, setup_rx) = crossbeam_channel::bounded(1);
    let handle = std::thread::Builder::new()
        .name("rt-loop".into())
        .spawn(move || {
            let (report, _guard) = apply_rt_setup(&options);
            // Created after mlockall so that the histograms are locked too.
            let runner = Runner::new(clock, &config);
            // The receiver waits for this; if it has gone, nobody reads the report either.
            let _ = setup_tx.send(report);
            let mut runner = runner?;
            let stop_reason = runner.run(&mut handler, &mut log, &stop);
            Ok(LoopOutcome {
                handler,
                stats: runner.into_stats(),
                stop: stop_reason,
                log_sent: log.sent(),
                log_dropped: log.dropped(),
            })
        })
        .map_err(|source| RtError::Spawn {
            what: "loop",
            source,
        })?;
    match setup_rx.recv() {
        Ok(report) => Ok((report, handle)),
        Err(_) => {
            let why = match handle.join() {
                Ok(Err(e)) => e.to_string(),
                Ok(Ok(_)) => "ended without a set-up report".into(),
                Err(_) => "panicked during set-up".into(),
            };
            Err(RtError::LoopThread(why))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rt::{CpuPin, ManualClock, spawn_logger};
    use std::time::Duration;

    const P: u64 = 1_000_000;

    fn config(releases: Option<u64>) -> LoopConfig {
        LoopConfig {
            releases,
            ..LoopConfig::default()
        }
    }

    fn skip_config(releases: Option<u64>) -> LoopConfig {
        LoopConfig {
            overrun: OverrunPolicy::Skip,
            ..config(releases)
        }
    }

    /// Runs `releases` releases; before the tick of release `stall_at` the loop wakes
    /// `stall_ns` late. Returns every tick seen and the statistics.
    fn stalled_run(config: LoopConfig, stall_at: u64, stall_ns: u64) -> (Vec<TickInfo>, LoopStats) {
        let clock = ManualClock::new(0);
        let mut runner = Runner::starting_at(clock.clone(), &config, 0).unwrap();
        let mut seen: Vec<TickInfo> = Vec::new();
        let mut handler = |t: &TickInfo, _: &mut LogSink<()>| {
            seen.push(*t);
            if t.release + 1 == stall_at {
                clock.delay_next_wake(stall_ns);
            }
            Flow::Continue
        };
        let reason = runner.run(&mut handler, &mut LogSink::none(), &AtomicBool::new(false));
        assert_eq!(reason, StopReason::Releases);
        (seen, runner.into_stats())
    }

    #[test]
    fn catch_up_runs_the_missed_releases_back_to_back_and_model_time_meets_wall_time() {
        // Release 3 wakes 10.5 periods late: releases 4..=13 are overdue (10 of them).
        let (seen, stats) = stalled_run(config(Some(20)), 3, 10 * P + P / 2);
        let releases: Vec<u64> = seen.iter().map(|t| t.release).collect();
        assert_eq!(releases, (0..20).collect::<Vec<_>>(), "no release is lost");
        assert!(seen.iter().enumerate().all(|(i, t)| t.index == i as u64));
        let late = seen[3];
        assert!(late.overrun() && !late.catch_up && !late.reanchored);
        assert_eq!((late.skipped, late.backlog), (0, 10));
        let catch_up: Vec<u64> = seen
            .iter()
            .filter(|t| t.catch_up)
            .map(|t| t.release)
            .collect();
        assert_eq!(catch_up, (4..=13).collect::<Vec<_>>(), "10 catch-up ticks");
        for t in &seen[4..=13] {
            assert_eq!(
                t.wake_ns,
                13 * P + P / 2,
                "run back to back, without sleeping"
            );
            assert_eq!(t.deadline_ns, t.release * P, "each with its own deadline");
            assert!(!t.overrun(), "release {} is part of the backlog", t.release);
        }
        let after = seen[14];
        assert!(!after.catch_up && after.lateness_ns == 0 && after.wake_ns == 14 * P);
        assert!(
            seen[14..]
                .iter()
                .all(|t| t.model_time_ns() == t.wall_time_ns() && t.model_lag_ns() == 0),
            "after the catch-up, model time is wall time"
        );
        assert_eq!(
            (
                stats.ticks,
                stats.overruns,
                stats.caught_up,
                stats.skipped,
                stats.reanchors
            ),
            (20, 1, 10, 0, 0)
        );
        assert_eq!(
            stats.max_model_lag_ns,
            10 * P + P / 2,
            "at release 3's wake-up"
        );
        assert_eq!((stats.model_time_ns, stats.wall_time_ns), (19 * P, 19 * P));
    }

    #[test]
    fn skip_policy_runs_the_same_stall_with_ten_fewer_ticks() {
        let (seen, stats) = stalled_run(skip_config(Some(20)), 3, 10 * P + P / 2);
        let releases: Vec<u64> = seen.iter().map(|t| t.release).collect();
        assert_eq!(releases, [0, 1, 2, 3, 14, 15, 16, 17, 18, 19]);
        assert!(
            seen.iter()
                .all(|t| !t.catch_up && !t.reanchored && t.backlog == 0)
        );
        assert_eq!(
            (
                stats.ticks,
                stats.overruns,
                stats.caught_up,
                stats.skipped,
                stats.reanchors
            ),
            (10, 1, 0, 10, 0)
        );
        assert_eq!(seen[9].model_lag_ns(), 10 * P, "model time lags for good");
    }

    #[test]
    fn a_stall_beyond_the_bound_catches_up_the_bound_and_reanchors() {
        let bounded = LoopConfig {
            overrun: OverrunPolicy::CatchUp { max_ticks: 4 },
            ..config(Some(20))
        };
        let (seen, stats) = stalled_run(bounded, 3, 10 * P + P / 2);
        let late = seen[3];
        assert!(late.overrun() && late.reanchored);
        assert_eq!((late.skipped, late.backlog), (6, 4));
        let releases: Vec<u64> = seen.iter().map(|t| t.release).collect();
        assert_eq!(
            releases,
            [0, 1, 2, 3, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19]
        );
        assert!(
            seen[4..8]
                .iter()
                .all(|t| t.catch_up && t.wake_ns == 13 * P + P / 2)
        );
        assert_eq!(
            (
                stats.ticks,
                stats.overruns,
                stats.caught_up,
                stats.skipped,
                stats.reanchors
            ),
            (14, 1, 4, 6, 1)
        );
        assert!(
            seen[8..].iter().all(|t| t.model_lag_ns() == 6 * P),
            "re-anchored: model time lags by the skipped releases"
        );
    }

    #[test]
    fn a_slow_catch_up_tick_is_a_new_overrun() {
        let clock = ManualClock::new(0);
        let mut runner = Runner::starting_at(clock.clone(), &config(Some(12)), 0).unwrap();
        let mut seen: Vec<TickInfo> = Vec::new();
        let mut handler = |t: &TickInfo, _: &mut LogSink<()>| {
            seen.push(*t);
            match t.release {
                2 => clock.delay_next_wake(3 * P + P / 2),
                // The first catch-up tick itself takes two periods.
                4 => clock.advance(2 * P),
                _ => {}
            }
            Flow::Continue
        };
        runner.run(&mut handler, &mut LogSink::none(), &AtomicBool::new(false));
        let flags: Vec<(u64, bool, bool, u64)> = seen
            .iter()
            .map(|t| (t.release, t.catch_up, t.overrun(), t.backlog))
            .collect();
        assert_eq!(
            &flags[3..9],
            &[
                (3, false, true, 3),
                (4, true, false, 2),
                (5, true, true, 3),
                (6, true, false, 2),
                (7, true, false, 1),
                (8, true, false, 0),
            ]
        );
        assert_eq!(runner.stats().ticks, 12);
        assert_eq!(runner.stats().overruns, 2);
    }

    fn no_rt() -> RtOptions {
        RtOptions {
            fifo_priority: None,
            lock_memory: false,
            cpu: CpuPin::None,
            hold_dma_latency: false,
            timer_slack_ns: None,
        }
    }

    #[test]
    fn late_wake_up_counts_one_overrun_and_skips_without_a_burst() {
        let clock = ManualClock::new(0);
        let mut runner = Runner::starting_at(clock.clone(), &skip_config(Some(10)), 0).unwrap();
        let mut seen: Vec<TickInfo> = Vec::new();
        let mut handler = |t: &TickInfo, _: &mut LogSink<()>| {
            seen.push(*t);
            if t.index == 2 {
                clock.delay_next_wake(5 * P / 2);
            }
            Flow::Continue
        };
        let reason = runner.run(&mut handler, &mut LogSink::none(), &AtomicBool::new(false));
        assert_eq!(reason, StopReason::Releases);
        let releases: Vec<u64> = seen.iter().map(|t| t.release).collect();
        assert_eq!(
            releases,
            vec![0, 1, 2, 3, 6, 7, 8, 9],
            "releases 4 and 5 skipped"
        );
        let late = seen[3];
        assert_eq!((late.lateness_ns, late.skipped), (5 * P / 2, 2));
        let after = seen[4];
        assert_eq!(
            after.wake_ns,
            6 * P,
            "the tick after the overrun waits for its release"
        );
        assert_eq!(after.lateness_ns, 0);
        assert!(seen.iter().enumerate().all(|(i, t)| t.index == i as u64));
        assert!(
            seen.iter().all(|t| t.deadline_ns == t.release * P),
            "deadlines on the grid"
        );
        let stats = runner.stats();
        assert_eq!((stats.ticks, stats.overruns, stats.skipped), (8, 1, 2));
        assert_eq!(
            stats.deadline_misses, 1,
            "tick 3 ended 1.5 periods after its successor's release"
        );
    }

    #[test]
    fn a_long_step_makes_the_next_tick_late_and_skips_one() {
        let clock = ManualClock::new(0);
        let mut runner = Runner::starting_at(clock.clone(), &skip_config(Some(6)), 0).unwrap();
        let mut releases = Vec::new();
        let mut handler = |t: &TickInfo, _: &mut LogSink<()>| {
            releases.push((t.release, t.skipped));
            if t.index == 1 {
                clock.advance(5 * P / 2);
            }
            Flow::Continue
        };
        runner.run(&mut handler, &mut LogSink::none(), &AtomicBool::new(false));
        assert_eq!(releases, vec![(0, 0), (1, 0), (2, 1), (4, 0), (5, 0)]);
        assert_eq!(runner.stats().overruns, 1);
        assert_eq!(
            runner.stats().step.max() / 1000,
            2500,
            "the step time is measured"
        );
    }

    #[test]
    fn stop_flag_stops_at_a_tick_boundary() {
        let clock = ManualClock::new(0);
        let mut runner = Runner::starting_at(clock, &config(None), 0).unwrap();
        let stop = AtomicBool::new(false);
        let mut completed = Vec::new();
        let mut handler = |t: &TickInfo, _: &mut LogSink<()>| {
            if t.index == 5 {
                // As a Ctrl-C arriving in the middle of a tick would.
                stop.store(true, Ordering::Release);
            }
            completed.push(t.index);
            Flow::Continue
        };
        assert_eq!(
            runner.run(&mut handler, &mut LogSink::none(), &stop),
            StopReason::StopFlag
        );
        assert_eq!(
            completed,
            vec![0, 1, 2, 3, 4, 5],
            "tick 5 completes, tick 6 never starts"
        );
        assert_eq!(runner.stats().ticks, 6);
    }

    #[test]
    fn handler_can_stop_the_loop() {
        let mut runner = Runner::starting_at(ManualClock::new(0), &config(None), 0).unwrap();
        let mut handler = |t: &TickInfo, _: &mut LogSink<()>| {
            if t.index == 3 {
                Flow::Stop
            } else {
                Flow::Continue
            }
        };
        let reason = runner.run(&mut handler, &mut LogSink::none(), &AtomicBool::new(false));
        assert_eq!((reason, runner.stats().ticks), (StopReason::Handler, 4));
    }

    #[test]
    fn a_slow_log_consumer_makes_the_loop_drop_and_count_never_block() {
        const CAPACITY: usize = 4;
        const TICKS: u64 = 50;
        let (gate_tx, gate_rx) = crossbeam_channel::bounded::<()>(0);
        let (mut sink, logger) =
            spawn_logger(CAPACITY, Duration::from_millis(1), move |_: TickInfo| {
                // Blocks until the test opens the gate (drops the sender) once the loop is done.
                let _ = gate_rx.recv();
            })
            .unwrap();
        let mut runner = Runner::starting_at(ManualClock::new(0), &config(Some(TICKS)), 0).unwrap();
        let mut handler = |t: &TickInfo, log: &mut LogSink<TickInfo>| {
            log.send(*t);
            Flow::Continue
        };
        runner.run(&mut handler, &mut sink, &AtomicBool::new(false));
        assert_eq!(
            runner.stats().ticks,
            TICKS,
            "every tick ran although the consumer was stuck"
        );
        assert_eq!(sink.sent() + sink.dropped(), TICKS);
        // The channel holds CAPACITY, and the consumer may have taken one out before blocking.
        assert!(sink.sent() <= CAPACITY as u64 + 1, "sent {}", sink.sent());
        assert!(sink.dropped() >= TICKS - CAPACITY as u64 - 1);
        let sent = sink.sent();
        drop(gate_tx);
        drop(sink);
        assert_eq!(
            logger.join().unwrap(),
            sent,
            "every accepted record reaches the consumer"
        );
    }

    #[test]
    fn spawned_loop_reports_setup_and_returns_the_handler() {
        let (sink, logger) = spawn_logger(1024, Duration::from_millis(1), |_: u64| {}).unwrap();
        let handler = |t: &TickInfo, log: &mut LogSink<u64>| {
            log.send(t.index);
            Flow::Continue
        };
        let (report, handle) = spawn_loop(
            no_rt(),
            ManualClock::new(0),
            config(Some(100)),
            handler,
            sink,
            Arc::new(AtomicBool::new(false)),
        )
        .unwrap();
        assert_eq!(report.steps.len(), 5);
        let outcome = handle.join().unwrap().unwrap();
        assert_eq!(
            (outcome.stop, outcome.stats.ticks),
            (StopReason::Releases, 100)
        );
        assert_eq!(outcome.log_sent + outcome.log_dropped, 100);
        assert_eq!(logger.join().unwrap(), outcome.log_sent);
    }

    #[test]
    fn a_phase_anchor_puts_release_zero_on_its_grid() {
        assert_eq!(first_on_grid(500, 1000, 10_000), 10_500);
        assert_eq!(first_on_grid(500, 1000, 10_500), 10_500);
        assert_eq!(first_on_grid(500, 1000, 10_501), 11_500);
        assert_eq!(first_on_grid(123_456_500, 1000, 10_001), 10_500);
        // Two loops anchored half a period apart keep that offset wherever they start.
        let period = 1_000_000;
        let clock = ManualClock::new(7_777_777);
        let anchor = 3_000_000;
        let plant = LoopConfig {
            phase_anchor_ns: Some(anchor),
            ..LoopConfig::default()
        };
        let ecu = LoopConfig {
            phase_anchor_ns: Some(anchor + period / 2),
            ..LoopConfig::default()
        };
        let p = Runner::new(clock.clone(), &plant).unwrap();
        clock.advance(12_345_678);
        let e = Runner::new(clock.clone(), &ecu).unwrap();
        let (p0, e0) = (
            p.schedule().next_deadline_ns(),
            e.schedule().next_deadline_ns(),
        );
        assert_eq!(p0 % period, anchor % period);
        assert_eq!((e0 - p0) % period, period / 2);
        assert!(p0 >= 7_777_777 + LoopConfig::default().start_delay_ns);
    }

    #[test]
    fn zero_period_is_an_error_from_the_thread() {
        let bad = LoopConfig {
            period_ns: 0,
            ..LoopConfig::default()
        };
        let handler = |_: &TickInfo, _: &mut LogSink<()>| Flow::Continue;
        let (_, handle) = spawn_loop(
            no_rt(),
            ManualClock::new(0),
            bad,
            handler,
            LogSink::none(),
            Arc::new(AtomicBool::new(false)),
        )
        .unwrap();
        assert!(matches!(handle.join().unwrap(), Err(RtError::ZeroPeriod)));
    }
}
