//! The codec: typed messages in SI units <-> CAN frames, by the layouts of the DBC.
//!
//! [`Codec::embedded`] parses `dbc/rollplant.dbc` once (see [`super::dbc`] for why at run time)
//! and looks every message and signal the plant uses up by name, so a DBC that lacks one, or
//! has it in an unusable shape, fails at start-up with an error naming it. After that,
//! [`Codec::encode`] and [`Codec::decode`] only copy bits in a stack buffer: no allocation, no
//! formatting, no panics on any frame.
//!
//! Encoding saturates each physical value to what its raw bits can hold (a 900 deg road-wheel
//! angle becomes the largest raw value, never a wrapped negative one) and writes the checksum of
//! a protected message. Decoding checks the identifier, the DLC and, for protected messages, the
//! checksum, then rejects any signal outside the DBC's `[min|max]` as
//! [`DecodeError::OutOfRange`]. Counters are not judged here: that needs history, see
//! [`super::supervision`].

use std::time::Duration;

use super::dbc::{Database, DbcError, MessageDef};
use super::e2e;
use super::frame::Frame;
use super::messages::Layouts;
use super::signal::SignalLayout;

/// Why a frame did not decode into the message asked for.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum DecodeError {
    /// The frame carries another message.
    #[error("{message}: frame has ID 0x{found:03X}, expected 0x{expected:03X}")]
    WrongId {
        /// Message asked for.
        message: &'static str,
        /// Its identifier.
        expected: u16,
        /// The frame's identifier.
        found: u16,
    },
    /// The frame has the wrong number of data bytes.
    #[error("{message}: frame has {found} data bytes, expected {expected}")]
    WrongDlc {
        /// Message asked for.
        message: &'static str,
        /// The DBC's length.
        expected: u8,
        /// The frame's length.
        found: u8,
    },
    /// Byte 7 of a protected message is not the CRC of bytes 0-6.
    #[error("{message}: checksum 0x{found:02X}, expected 0x{expected:02X}")]
    BadChecksum {
        /// Message asked for.
        message: &'static str,
        /// The CRC of the frame's bytes 0-6.
        expected: u8,
        /// The frame's byte 7.
        found: u8,
    },
    /// A signal's value lies outside the DBC's `[min|max]` (or names no known enum value).
    #[error("{message}.{signal} = {value} is outside the DBC range")]
    OutOfRange {
        /// Message asked for.
        message: &'static str,
        /// Signal name.
        signal: &'static str,
        /// Physical value in DBC units.
        value: f64,
    },
}

/// A signal looked up by name at start-up.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Sig {
    name: &'static str,
    layout: SignalLayout,
}

impl Sig {
    pub(crate) fn load(message: &MessageDef, name: &'static str) -> Result<Self, DbcError> {
        Ok(Self {
            name,
            layout: message.signal(name)?.layout(),
        })
    }

    /// Like [`load`](Self::load), and also requires an unsigned integer of exactly `bits` bits
    /// with factor 1 and offset 0 (counters, checksums, enums, flags).
    pub(crate) fn load_integer(
        message: &MessageDef,
        name: &'static str,
        bits: u8,
    ) -> Result<Self, DbcError> {
        let sig = Self::load(message, name)?;
        let l = sig.layout;
        if l.bits() != bits || l.is_signed() || l.factor() != 1.0 || l.offset() != 0.0 {
            return Err(DbcError::WrongShape {
                message: message.name().to_owned(),
                what: format!("signal {name} must be an unsigned {bits}-bit integer (1,0)"),
            });
        }
        Ok(sig)
    }

    /// Like [`load_integer`](Self::load_integer), and also requires the DBC's `VAL_` table to be
    /// exactly `names` (raw value, name), so that the Rust enum and the DBC cannot drift apart.
    pub(crate) fn load_enum(
        message: &MessageDef,
        name: &'static str,
        bits: u8,
        names: &[(i64, &str)],
    ) -> Result<Self, DbcError> {
        let sig = Self::load_integer(message, name, bits)?;
        let table = message.signal(name)?.value_names();
        let same = table.len() == names.len()
            && names
                .iter()
                .all(|(raw, n)| table.iter().any(|(r, t)| r == raw && t == n));
        if !same {
            let want: Vec<String> = names.iter().map(|(r, n)| format!("{r} \"{n}\"")).collect();
            return Err(DbcError::WrongShape {
                message: message.name().to_owned(),
                what: format!("signal {name} needs the VAL_ table {}", want.join(" ")),
            });
        }
        Ok(sig)
    }

    pub(crate) fn layout(&self) -> SignalLayout {
        self.layout
    }

    /// Physical value in DBC units, rejected if outside `[min|max]`.
    pub(crate) fn read(&self, message: &'static str, data: &[u8; 8]) -> Result<f64, DecodeError> {
        let value = self.layout.get(data);
        if self.layout.in_range(value) {
            Ok(value)
        } else {
            Err(DecodeError::OutOfRange {
                message,
                signal: self.name,
                value,
            })
        }
    }

    /// Raw integer, rejected if outside `[min|max]` (for enums and counts).
    pub(crate) fn read_raw(
        &self,
        message: &'static str,
        data: &[u8; 8],
    ) -> Result<i64, DecodeError> {
        self.read(message, data).map(|_| self.layout.get_raw(data))
    }

    /// An `OutOfRange` error for a raw value that passed `[min|max]` but names no enum value.
    pub(crate) fn unknown(&self, message: &'static str, raw: i64) -> DecodeError {
        DecodeError::OutOfRange {
            message,
            signal: self.name,
            value: raw as f64,
        }
    }

    /// Writes a physical value in DBC units, saturated.
    pub(crate) fn write(&self, data: &mut [u8; 8], value: f64) {
        self.layout.put(data, value);
    }

    /// Writes the low bits of a raw integer (wraps: for counters).
    pub(crate) fn write_raw(&self, data: &mut [u8; 8], raw: i64) {
        self.layout.put_raw(data, raw);
    }
}

/// A message as the codec uses it, looked up by name at start-up: identifier, length, period
/// and, for a protected message, its counter.
#[derive(Debug, Clone, Copy)]
pub struct MessageLayout {
    pub(crate) name: &'static str,
    pub(crate) id: u16,
    pub(crate) dlc: u8,
    pub(crate) period: Duration,
    /// The 4-bit counter of a protected message.
    pub(crate) counter: Option<Sig>,
}

impl MessageLayout {
    /// The message's name in the DBC.
    pub fn name(&self) -> &'static str {
        self.name
    }

    /// The 11-bit identifier.
    pub fn id(&self) -> u16 {
        self.id
    }

    /// The number of data bytes.
    pub fn dlc(&self) -> u8 {
        self.dlc
    }

    /// The period (`GenMsgCycleTime`).
    pub fn period(&self) -> Duration {
        self.period
    }

    /// Whether the message carries a counter and a checksum.
    pub fn is_protected(&self) -> bool {
        self.counter.is_some()
    }

    /// Looks the message up; requires a period. A protected message must also be 8 bytes with a
    /// 4-bit `Counter` and an 8-bit `Checksum` that fills byte 7.
    pub(crate) fn load<'db>(
        db: &'db Database,
        name: &'static str,
        protected: bool,
    ) -> Result<(Self, &'db MessageDef), DbcError> {
        let def = db.message(name)?;
        let shape = |what: &str| DbcError::WrongShape {
            message: name.to_owned(),
            what: what.to_owned(),
        };
        let period = def
            .cycle_time()
            .ok_or_else(|| shape("needs a GenMsgCycleTime attribute above 0"))?;
        let counter = if protected {
            if def.dlc() != 8 {
                return Err(shape("a protected message must have 8 data bytes"));
            }
            let checksum = Sig::load_integer(def, "Checksum", 8)?;
            if checksum.layout.start_bit() != 8 * e2e::CHECKSUM_BYTE as u8 {
                return Err(shape("Checksum must fill byte 7 (start bit 56)"));
            }
            Some(Sig::load_integer(def, "Counter", 4)?)
        } else {
            None
        };
        Ok((
            Self {
                name,
                id: def.id(),
                dlc: def.dlc(),
                period,
                counter,
            },
            def,
        ))
    }

    /// Checks identifier, DLC and (if protected) checksum; returns the padded data bytes.
    pub(crate) fn open(&self, frame: &Frame) -> Result<[u8; 8], DecodeError> {
        if frame.id() != u32::from(self.id) {
            return Err(DecodeError::WrongId {
                message: self.name,
                expected: self.id,
                found: frame.id() as u16,
            });
        }
        let data = self.open_payload(frame)?;
        if self.counter.is_some() {
            e2e::verify(&data).map_err(|(expected, found)| DecodeError::BadChecksum {
                message: self.name,
                expected,
                found,
            })?;
        }
        Ok(data)
    }

    /// DLC check only, for callers that have matched the identifier themselves.
    pub(crate) fn open_payload(&self, frame: &Frame) -> Result<[u8; 8], DecodeError> {
        if frame.len() != usize::from(self.dlc) {
            return Err(DecodeError::WrongDlc {
                message: self.name,
                expected: self.dlc,
                found: frame.len() as u8,
            });
        }
        let mut data = [0u8; 8];
        data[..frame.len()].copy_from_slice(frame.data());
        Ok(data)
    }

    /// The counter of a protected message's bytes (0 for an unprotected message).
    pub(crate) fn counter_of(&self, data: &[u8; 8]) -> u8 {
        self.counter
            .map_or(0, |c| (c.layout.get_raw(data) & 0x0F) as u8)
    }

    /// Writes the counter (if protected) and the checksum, and builds the frame.
    pub(crate) fn seal(&self, mut data: [u8; 8], counter: u8) -> Frame {
        if let Some(c) = self.counter {
            c.write_raw(&mut data, i64::from(counter));
            e2e::protect(&mut data);
        }
        match Frame::new(u32::from(self.id), &data[..usize::from(self.dlc)]) {
            Ok(frame) => frame,
            // `Database` accepted only 11-bit identifiers and at most 8 bytes.
            Err(e) => unreachable!("layout checked at load: {e}"),
        }
    }
}

pub(crate) mod sealed {
    /// Keeps [`super::CanMessage`] to the messages of this crate.
    pub trait Sealed {}
}

/// A typed message of the rollplant DBC (SI units in its fields).
pub trait CanMessage: Sized + Copy + sealed::Sealed {
    /// The message's name in the DBC.
    const NAME: &'static str;
    /// The message's layout in `codec`.
    fn layout(codec: &Codec) -> &MessageLayout;
    #[doc(hidden)]
    fn write(&self, codec: &Codec) -> Frame;
    #[doc(hidden)]
    fn read(codec: &Codec, frame: &Frame) -> Result<Self, DecodeError>;
}

/// Implements [`CanMessage`] for a message type whose layout lives in `Layouts::$field`.
macro_rules! can_message {
    ($ty:ty, $name:literal, $field:ident) => {
        impl crate::can::codec::sealed::Sealed for $ty {}
        impl crate::can::codec::CanMessage for $ty {
            const NAME: &'static str = $name;
            fn layout(codec: &crate::can::codec::Codec) -> &crate::can::codec::MessageLayout {
                &codec.layouts.$field.msg
            }
            fn write(&self, codec: &crate::can::codec::Codec) -> crate::can::frame::Frame {
                codec.layouts.$field.encode(self)
            }
            fn read(
                codec: &crate::can::codec::Codec,
                frame: &crate::can::frame::Frame,
            ) -> Result<Self, crate::can::codec::DecodeError> {
                codec.layouts.$field.decode(frame)
            }
        }
    };
}
pub(crate) use can_message;

/// Encodes and decodes the rollplant messages by a DBC's layouts.
#[derive(Debug, Clone)]
pub struct Codec {
    database: Database,
    pub(crate) layouts: Layouts,
}

impl Codec {
    /// Builds the codec from the embedded `dbc/rollplant.dbc`.
    pub fn embedded() -> Result<Self, DbcError> {
        Self::new(Database::embedded()?)
    }

    /// Builds the codec from a parsed DBC; fails if a message or signal the plant uses is
    /// missing or has an unusable shape.
    pub fn new(database: Database) -> Result<Self, DbcError> {
        let layouts = Layouts::load(&database)?;
        Ok(Self { database, layouts })
    }

    /// The DBC the codec was built from.
    pub fn database(&self) -> &Database {
        &self.database
    }

    /// Encodes a message (values saturated to the raw range; checksum filled in).
    pub fn encode<M: CanMessage>(&self, message: &M) -> Frame {
        message.write(self)
    }

    /// Decodes a frame as message `M`.
    pub fn decode<M: CanMessage>(&self, frame: &Frame) -> Result<M, DecodeError> {
        M::read(self, frame)
    }

    /// Identifier, length and period of message `M`.
    pub fn layout<M: CanMessage>(&self) -> &MessageLayout {
        M::layout(self)
    }
}
