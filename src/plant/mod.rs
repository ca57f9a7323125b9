//! The plant as the bus sees it: commands in, model steps, state frames out.
//!
//! [`Plant`] is deterministic and owns no clock: the caller gives it the received frames and
//! the time of each tick, so the same code serves the real-time loop, lockstep replays and the
//! offline simulator's candump output. Per tick: take the frames that arrived
//! ([`Plant::receive`]), then [`Plant::tick`] applies the valid commands, advances the model one
//! step and publishes each message whose period (the bus profile's, else the DBC's
//! `GenMsgCycleTime`) is due.

mod build;
mod bus_loop;
mod core;
pub mod fault_ctrl;
pub mod inject;
mod mode;
mod publish;
pub mod realtime;
mod replay;
mod settings;

pub use build::{command_filter, overrun_policy, plant_filter};
pub use bus_loop::{BusErrors, LogRecord, MAX_FRAMES_PER_TICK, PlantOnBus};
pub use core::{
    FaultCtrlCounts, FaultCtrlRejected, Plant, PlantCounters, TickRecord, TickTiming,
    bar_mode_code, bar_mode_of_code, run_command,
};
pub use mode::{NO_STEER_YET, PlantMode};
pub use publish::{
    Publisher, Status, faults_from_values, offline_frames, output_values, outputs_from_values,
};
pub use realtime::{EcuMessageCount, PlantSummary, RealTimeSettings, Recorder};
pub use replay::{
    Mismatch, ReplayError, ReplayReport, SignalDiff, differing_signals, output_name, replay,
};
pub use settings::{DEFAULT_MAX_CATCH_UP_S, OverrunSetting, PlantSettings, SteerFallback};
