//! The plant's bus contract: which DBC it speaks and which signal carries each plant quantity.
//!
//! A bus profile ([`BusProfile`], `hil-config/bus/*.toml`) names a DBC and maps plant
//! quantities ([`quantity`]) onto its signals; the mapped codec ([`MessageMap`]) encodes and
//! decodes those messages with no allocation, [`supervision`] is the one receive pass (every
//! received command judged, decoded into SI units, each checksum computed once),
//! and [`FaultBits`] are the faults the plant reports. The generic CAN machinery underneath
//! (frames, DBC parsing, signal layouts, E2E checksums, logs, transports) is [`crate::can`].

pub mod ecu_messages;
mod faults;
mod message_map;
pub mod profile;
pub mod quantity;
pub mod restbus;
pub mod supervision;

pub use faults::FaultBits;
pub use message_map::{DecodeError, MessageMap, Protected};
pub use profile::{BusProfile, LOAD_WARNING, MessageLoad, SentMessage};
