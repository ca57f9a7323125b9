//! The run-time codec of one mapped message: plant quantities <-> a CAN frame.
//!
//! A [`MessageMap`] is built once from a bus profile (see [`super::profile`]): each mapped
//! signal is bound to a quantity's slot in a values array, with the profile's affine map
//! between the two resolved in both directions. After that, [`MessageMap::encode`] and
//! [`MessageMap::decode`] only copy bits in a stack buffer: no allocation, no formatting, no
//! panics on any frame.
//!
//! Encoding starts from a template holding every unmapped signal's DBC start value
//! (`GenSigStartValue`, else raw 0), writes each mapped value saturated to what its bits can
//! hold (a wrapping quantity such as the tick counter wraps instead), then the counter and
//! last the checksum. Decoding checks the length and the checksum, then rejects a mapped signal
//! outside its DBC `[min|max]`; counters are judged by [`super::supervision`], which needs
//! history.

use std::time::Duration;

use super::quantity::Kind;
use crate::can::SignalLayout;
use crate::can::e2e::Protection;
use crate::can::{CanId, FD_MAX_LEN, Frame};

/// `y = factor * x + offset`, skipped exactly when it is the identity (so that a value passes
/// through bit for bit, the sign of zero included).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Affine {
    pub(crate) factor: f64,
    pub(crate) offset: f64,
}

impl Affine {
    pub(crate) fn apply(self, x: f64) -> f64 {
        if self.factor == 1.0 && self.offset == 0.0 {
            x
        } else {
            self.factor * x + self.offset
        }
    }

    pub(crate) fn inverse(self) -> Self {
        Self {
            factor: 1.0 / self.factor,
            offset: -self.offset / self.factor,
        }
    }
}

/// One mapped signal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Binding {
    /// Index of the signal in its DBC message.
    pub(crate) signal: usize,
    /// Slot of the quantity in the values array.
    pub(crate) quantity: usize,
    pub(crate) layout: SignalLayout,
    /// Quantity from signal value.
    pub(crate) from_signal: Affine,
    /// Signal value from quantity.
    pub(crate) to_signal: Affine,
    pub(crate) kind: Kind,
    /// The multiplexor value under which the signal is in the frame, if multiplexed.
    pub(crate) page: Option<u64>,
    /// Sign-magnitude encoding: the signal holds the magnitude, this 1-bit signal the sign
    /// (1 = negative).
    pub(crate) sign: Option<SignalLayout>,
}

/// A message's alive counter and checksum.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Protected {
    /// Checksum profile and byte.
    pub protection: Protection,
    /// The counter signal.
    pub counter: SignalLayout,
    /// Values the counter takes.
    pub modulo: u64,
    /// The largest counter step accepted as "no frame lost", as AUTOSAR E2E's MaxDeltaCounter
    /// (1..modulo-1; default 1: every frame must step the counter by exactly one).
    pub max_delta: u64,
}

/// Why a frame did not decode.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum DecodeError {
    /// The frame carries another message.
    #[error("frame has ID {found}, expected {expected}")]
    WrongId {
        /// The message's identifier.
        expected: CanId,
        /// The frame's identifier.
        found: CanId,
    },
    /// The frame has the wrong number of data bytes (or is classic where the DBC says FD).
    #[error("frame has {found} data bytes, expected {expected}")]
    WrongLength {
        /// The DBC's length on the wire.
        expected: u8,
        /// The frame's length.
        found: u8,
    },
    /// The checksum byte does not match.
    #[error("checksum 0x{found:02X}, expected 0x{expected:02X}")]
    BadChecksum {
        /// The checksum of the frame's other bytes.
        expected: u8,
        /// The frame's checksum byte.
        found: u8,
    },
    /// A mapped signal lies outside its DBC `[min|max]`.
    #[error("signal #{signal} = {value} is outside the DBC range")]
    OutOfRange {
        /// Index of the signal in its DBC message.
        signal: usize,
        /// Physical value in DBC units.
        value: f64,
    },
}

/// A DBC message bound to plant quantities, ready to encode and decode.
#[derive(Debug, Clone, PartialEq)]
pub struct MessageMap {
    pub(crate) name: String,
    pub(crate) id: CanId,
    pub(crate) frame_len: usize,
    pub(crate) fd: bool,
    pub(crate) brs: bool,
    pub(crate) period: Duration,
    pub(crate) bindings: Vec<Binding>,
    pub(crate) template: [u8; FD_MAX_LEN],
    pub(crate) protected: Option<Protected>,
    /// The top-level multiplexor and the values under which mapped signals are sent, one frame
    /// per value each period (empty: one frame).
    pub(crate) switch: Option<SignalLayout>,
    pub(crate) pages: Vec<u64>,
}

impl MessageMap {
    /// The message's name in the DBC.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The identifier.
    pub fn id(&self) -> CanId {
        self.id
    }

    /// Data bytes on the wire.
    pub fn frame_len(&self) -> usize {
        self.frame_len
    }

    /// Whether it is sent as CAN FD.
    pub fn is_fd(&self) -> bool {
        self.fd
    }

    /// The period (the profile's `period_s`, else `GenMsgCycleTime`).
    pub fn period(&self) -> Duration {
        self.period
    }

    /// The counter and checksum, if protected.
    pub fn protected(&self) -> Option<&Protected> {
        self.protected.as_ref()
    }

    /// Frames per period: one per multiplexor page (at least one).
    pub fn pages(&self) -> usize {
        self.pages.len().max(1)
    }

    /// Whether quantity slot `quantity` is mapped in this message.
    pub fn carries(&self, quantity: usize) -> bool {
        self.bindings.iter().any(|b| b.quantity == quantity)
    }

    /// Encodes page `page` with `values` (indexed by quantity slot; NaN leaves the signal at
    /// its start value) and counter value `counter` (taken modulo the counter's range).
    pub fn encode(&self, values: &[f64], counter: u64, page: usize) -> Frame {
        let mut buf = self.template;
        let data = &mut buf[..self.frame_len];
        let page_value = self.pages.get(page).copied();
        if let (Some(switch), Some(v)) = (self.switch, page_value) {
            switch.put_bits(data, v);
        }
        for b in &self.bindings {
            if b.page.is_some() && b.page != page_value {
                continue;
            }
            let Some(&v) = values.get(b.quantity) else {
                continue;
            };
            if v.is_nan() {
                continue;
            }
            let mut s = b.to_signal.apply(v);
            if let Some(sign) = b.sign {
                sign.put_bits(data, u64::from(s < 0.0));
                s = s.abs();
            }
            match b.kind {
                Kind::Wrapping => {
                    let raw = ((s - b.layout.offset()) / b.layout.factor()).round();
                    // Wrap in the signal's bits; `as` saturates only beyond i64.
                    b.layout.put_bits(data, raw as i64 as u64);
                }
                Kind::Value | Kind::Code => b.layout.put(data, s),
            }
        }
        if let Some(p) = &self.protected {
            let c = counter % p.modulo.max(1);
            p.counter.put_bits(data, c);
            p.protection.seal(data, c);
        }
        let frame = if self.fd {
            Frame::fd(self.id, data, self.brs)
        } else {
            Frame::classic(self.id, data)
        };
        // The length was checked when the map was built, so this never falls back.
        frame.unwrap_or_default()
    }

    /// The counter value of an already length-checked frame, if the message has one.
    pub fn counter_of(&self, frame: &Frame) -> Option<u64> {
        self.protected
            .as_ref()
            .map(|p| p.counter.get_bits(frame.data()))
    }

    /// Checks identifier, length and checksum (computing the checksum once); returns the
    /// frame's counter if the message has one.
    pub(super) fn check(&self, frame: &Frame) -> Result<Option<u64>, DecodeError> {
        self.check_shape(frame)?;
        let Some(p) = &self.protected else {
            return Ok(None);
        };
        let counter = p.counter.get_bits(frame.data());
        p.protection
            .verify(frame.data(), counter)
            .map_err(|(expected, found)| DecodeError::BadChecksum { expected, found })?;
        Ok(Some(counter))
    }

    /// Decodes a frame into `values` (indexed by quantity slot): checks it, then writes every
    /// mapped signal present in it. On an out-of-range signal nothing is written.
    pub fn decode(&self, frame: &Frame, values: &mut [f64]) -> Result<(), DecodeError> {
        self.check(frame)?;
        self.decode_checked(frame, values)
    }

    /// [`decode`](Self::decode) without the checksum: identifier and length checked, then the
    /// signals, for a frame whose checksum does not matter (a report of what an edited frame
    /// carries).
    pub fn decode_unprotected(&self, frame: &Frame, values: &mut [f64]) -> Result<(), DecodeError> {
        self.check_shape(frame)?;
        self.decode_checked(frame, values)
    }

    /// Checks identifier and length.
    fn check_shape(&self, frame: &Frame) -> Result<(), DecodeError> {
        if frame.can_id() != self.id {
            return Err(DecodeError::WrongId {
                expected: self.id,
                found: frame.can_id(),
            });
        }
        if frame.len() != self.frame_len || frame.is_fd() != self.fd {
            return Err(DecodeError::WrongLength {
                expected: self.frame_len as u8,
                found: frame.len() as u8,
            });
        }
        Ok(())
    }

    /// [`decode`](Self::decode) for a frame [`check`](Self::check) has passed: the signals'
    /// ranges and values only, no checksum again.
    pub(super) fn decode_checked(
        &self,
        frame: &Frame,
        values: &mut [f64],
    ) -> Result<(), DecodeError> {
        let data = frame.data();
        let page = self.switch.map(|s| s.get_bits(data));
        for b in &self.bindings {
            if b.page.is_some() && b.page != page {
                continue;
            }
            let s = b.layout.get(data);
            if !b.layout.in_range(s) {
                return Err(DecodeError::OutOfRange {
                    signal: b.signal,
                    value: s,
                });
            }
        }
        for b in &self.bindings {
            if b.page.is_some() && b.page != page {
                continue;
            }
            if let Some(slot) = values.get_mut(b.quantity) {
                let mut s = b.layout.get(data);
                if b.sign.is_some_and(|sign| sign.get_bits(data) != 0) {
                    s = -s;
                }
                *slot = b.from_signal.apply(s);
            }
        }
        Ok(())
    }
}
