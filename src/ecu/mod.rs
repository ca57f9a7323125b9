//! The ECU side of the bench: a steering-rule player and an active stabilizer bar controller
//! that talk to the plant over CAN exactly as an ECU would, in a session of their own real-time
//! loop (`rollplant ecu`, and the ECU half of `rollplant bench` and `rollplant test`).
//!
//! The round-trip latency, a STEER_CMD to the first ROLL_STATE that reflects it, is defined at
//! [`LatencyMeter`] by ROLL_STATE's `SteerCounterEcho`; the ECU's session (listen, reset, run) at
//! [`EcuOnBus`].

mod controller;
mod controller_on_bus;
mod ecu_on_bus;
mod ecu_report;
mod inbox;
mod latency;
mod observer;
mod outbox;
mod phase;
mod records;
mod session;

pub use controller::{ActiveBarPid, Controller, GuardedPid, PidSettings};
pub use controller_on_bus::{ControllerCounts, ControllerOnBus};
pub use ecu_on_bus::{EcuError, EcuOnBus, EcuPlan};
pub use ecu_report::{EcuReport, SessionCase};
pub use latency::{Applied, LatencyCounts, LatencyMeter};
pub use observer::Observer;
pub use phase::{SessionPhase, align_to_plant, parse_offset};
pub use records::{EcuCounters, EcuLog};
pub use session::{ROLL_TIMEOUT_S, SessionBus, ecu_rt_options, run_session};
