//! The real-time loop machinery: clock, schedule, OS set-up, statistics, logging, the runner.
//!
//! The runner is generic over the work done per tick ([`TickHandler`]); the plant wires its model
//! step and CAN I/O into it, and `rollplant jitter` (`src/tools/`, a room above the plant: tools,
//! not loop machinery) measures it against cyclictest.
//!
//! # Overrun policy
//! Releases lie on the grid `t0 + k * period` (absolute deadlines on CLOCK_MONOTONIC, never a
//! relative sleep). A tick that wakes more than one period after its deadline is an *overrun*,
//! and every later release whose deadline had already passed when it woke is *overdue*. The
//! policy ([`OverrunPolicy`], [`LoopConfig::overrun`]) decides what happens to those:
//!
//! - **Catch up** (the default; the plant's `[loop] overrun = "catch_up"`): the overdue releases
//!   are run back to back, without sleeping, each a normal tick with its own release index and
//!   deadline and [`TickInfo::catch_up`] set, so that model time stays locked to wall time. A
//!   tick 2.5 periods late at release `k` is followed at once by releases `k + 1` and `k + 2`,
//!   and release `k + 3` waits for its deadline. At most `max_ticks` (the plant's
//!   `max_catch_up_s`, 50 ms) are caught up after one wake-up: when more are overdue the oldest
//!   of them are skipped, the tick is marked [`TickInfo::reanchored`] and counted as a
//!   re-anchoring, and from then on model time lags wall time by the skipped releases. A
//!   catch-up tick is an overrun only if it wakes later than its place in the backlog (the loop
//!   fell further behind).
//! - **Skip** (`overrun = "skip"`; `rollplant jitter` and the emulated ECU use it): every overdue
//!   release is skipped and the loop sleeps until the first release still in the future, so
//!   there is never a burst. A tick 2.5 periods late skips 2 releases, and the next tick runs on
//!   time at release `k + 3`. This is the rule cyclictest applies to its own wake-ups, so the two
//!   overrun counts compare like for like.
//!
//! Either way the handler is called once per executed tick and advances the model by exactly one
//! nominal period, so model time is always [`TickInfo::index`] `* period`; it never jumps.
//! [`TickInfo::release`] is the wall-clock grid index (it jumps over skipped releases), and
//! [`TickInfo::model_lag_ns`] is wall time since release 0 minus model time at the wake-up;
//! [`LoopStats`] counts caught-up steps, skipped releases and re-anchorings and keeps the
//! largest lag.

mod clock;
mod error;
mod lockstep;
mod log;
mod os_setup;
mod runner;
mod schedule;
mod stalls;
pub(crate) mod stats;
mod stop;

pub use clock::{Clock, ManualClock, MonotonicClock};
pub use error::RtError;
pub use lockstep::lockstep_runner;
pub use log::{LogSink, LogThread, spawn_logger};
pub use os_setup::{
    CpuPin, RtGuard, RtOptions, SetupReport, SetupStep, StepOutcome, apply_rt_setup,
};
pub use runner::{
    Flow, LoopConfig, LoopJoin, LoopOutcome, Runner, StopReason, TickHandler, spawn_loop,
};
pub use schedule::{OverrunPolicy, Schedule, TickInfo, due_between, is_due};
pub use stalls::{STALLS_KEPT, Stall, StallLog, Stalls};
pub use stats::{LoopStats, LoopTiming, Percentiles, ascii_histogram};
pub use stop::stop_on_ctrl_c;
