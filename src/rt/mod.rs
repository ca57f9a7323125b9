//! The real-time loop machinery: clock, schedule, OS set-up, statistics, logging, the runner.
//!
//! The runner is generic over the work done per tick ([`TickHandler`]); the plant wires its model
//! step and CAN I/O into it, and `rollplant jitter` ([`jitter`]) measures it against cyclictest.
//!
//! # Overrun policy
//! Releases lie on the grid `t0 + k * period` (absolute deadlines on CLOCK_MONOTONIC, never a
//! relative sleep). A tick that wakes more than one period after its deadline is an *overrun*.
//! It still runs, once, and every later release whose deadline had already passed when it woke is
//! *skipped*: the loop then sleeps until the first release still in the future, so there is never
//! a burst of catch-up steps. A tick 2.5 periods late therefore skips 2 releases, and the next tick
//! runs on time at release `k + 3`. This is the rule cyclictest applies to its own wake-ups, so the
//! two overrun counts compare like for like.
//!
//! Model time stays on the tick grid: the handler is called once per executed tick and advances
//! the model by exactly one nominal period, so model time is always
//! [`TickInfo::index`] `* period`. It does not jump to catch up with wall time: after a skip the
//! model lags wall time by the skipped releases, which [`TickInfo::skipped`] reports on the late
//! tick and [`TickInfo::release`] (the wall-clock grid index, which jumps) shows on every tick.

mod args;
mod clock;
mod cyclictest;
mod error;
pub mod jitter;
mod lockstep;
mod log;
mod os_setup;
mod runner;
mod schedule;
mod stats;
mod stop;
mod svg;

pub use args::RtArgs;
pub use clock::{Clock, ManualClock, MonotonicClock};
pub use cyclictest::{CyclictestRun, CyclictestSettings};
pub use error::RtError;
pub use lockstep::lockstep_runner;
pub use log::{LogSink, LogThread, spawn_logger};
pub use os_setup::{
    CpuPin, RtGuard, RtOptions, SetupReport, SetupStep, StepOutcome, apply_rt_setup,
};
pub use runner::{
    Flow, LoopConfig, LoopJoin, LoopOutcome, Runner, StopReason, TickHandler, spawn_loop,
};
pub use schedule::{Schedule, TickInfo, due_between, is_due};
pub use stats::{LoopStats, LoopTiming, Percentiles, ascii_histogram};
pub use stop::stop_on_ctrl_c;
pub use svg::write_svg_histograms;
