//! The CAN side of the plant: frames, the DBC codec, logs and transports.

mod frame;
pub mod transport;

pub use frame::{Frame, FrameError};
