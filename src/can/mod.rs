//! Generic CAN: frames (classic and FD, standard and extended IDs), DBC databases and signal
//! layouts, E2E checksums, candump logs and the transports. Nothing here knows the plant: its
//! bus contract (profiles, quantities, the mapped codec, supervision) is [`crate::bus`].

pub mod bus_load;
pub mod candump;
pub mod dbc;
pub mod e2e;
mod frame;
mod send_type;
mod signal;
pub mod transport;

pub use frame::{
    CanId, FD_LENGTHS, FD_MAX_LEN, Frame, FrameError, MAX_EXTENDED_ID, MAX_STANDARD_ID,
};
pub use send_type::{SendKind, SendSpec};
pub use signal::{ByteOrder, LayoutError, SignalLayout, ValueKind};
