//! The ECU side of the bench: a steering-rule player and an active stabilizer bar controller
//! that talk to the plant over CAN exactly as an ECU would (`rollplant ecu`), and the plant and
//! that ECU together in one process (`rollplant bench`).
//!
//! The round-trip latency, a STEER_CMD to the first ROLL_STATE that reflects it, is defined at
//! [`LatencyMeter`] by ROLL_STATE's `SteerCounterEcho`; the ECU's session (listen, reset, run) at
//! [`EcuOnBus`].

mod controller;
mod ecu;
mod ecu_on_bus;
mod ecu_report;
mod latency;
mod observer;
mod pair;
mod phase;

pub use controller::{ActiveBarPid, Controller, PidSettings};
pub use ecu::{EcuArgs, PlayArgs, ROLL_TIMEOUT_S, SessionBus, plan_from, run_ecu, run_session};
pub use ecu_on_bus::{EcuCounters, EcuError, EcuLog, EcuOnBus, EcuPlan};
pub use ecu_report::{Case, EcuReport};
pub use latency::{Applied, LatencyCounts, LatencyMeter};
pub use observer::Observer;
pub use pair::{BENCH_VCAN, BenchArgs, BenchReport, choose_bus, run_bench};
pub use phase::SessionPhase;
