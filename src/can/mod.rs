//! The CAN side of the plant: frames, the DBC codec, logs and transports.

pub mod candump;
mod codec;
pub mod dbc;
pub mod e2e;
mod faults;
mod frame;
mod messages;
mod signal;
pub mod supervision;
pub mod transport;

pub use codec::{CanMessage, Codec, DecodeError, MessageLayout};
pub use faults::FaultBits;
pub use frame::{CanId, FD_LENGTHS, Frame, FrameError};
pub use messages::{
    AbarCmd, BarMode, BarState, Motion, PlantCtrl, PlantMode, PlantStatus, Position, RollState,
    RunCommand, SteerCmd, WheelLoads,
};
pub use signal::SignalLayout;
