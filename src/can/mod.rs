//! The CAN side of the plant: frames, DBC databases, bus profiles, the codec, logs and
//! transports.
//!
//! A bus profile ([`profile::BusProfile`]) names a DBC and maps plant quantities
//! ([`quantity`]) onto its signals; the codec ([`MessageMap`]) encodes and decodes the mapped
//! messages with no allocation, and [`supervision`] judges every received command.

pub mod candump;
mod codec;
pub mod dbc;
pub mod e2e;
mod faults;
mod frame;
pub mod profile;
pub mod quantity;
mod signal;
pub mod supervision;
pub mod transport;

pub use codec::{DecodeError, MessageMap, Protected};
pub use faults::FaultBits;
pub use frame::{CanId, FD_LENGTHS, Frame, FrameError, MAX_EXTENDED_ID, MAX_STANDARD_ID};
pub use profile::BusProfile;
pub use signal::{ByteOrder, LayoutError, SignalLayout, ValueKind};
