//! A CAN data frame, classic or FD, with an 11- or 29-bit identifier, independent of any socket.

use std::fmt;

/// Largest 11-bit standard identifier.
pub const MAX_STANDARD_ID: u16 = 0x7FF;

/// Largest 29-bit extended identifier.
pub const MAX_EXTENDED_ID: u32 = 0x1FFF_FFFF;

/// Most data bytes of a classic frame.
pub const CLASSIC_MAX_LEN: usize = 8;

/// Most data bytes of a CAN FD frame.
pub const FD_MAX_LEN: usize = 64;

/// The data lengths a CAN FD frame can have (its DLC codes 0-15).
pub const FD_LENGTHS: [usize; 16] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64];

/// A CAN identifier: 11-bit standard or 29-bit extended. The two are different identifiers
/// even with the same number (`0x100` and `0x00000100` are not the same message).
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct CanId {
    raw: u32,
    extended: bool,
}

impl CanId {
    /// An 11-bit identifier; `None` above 0x7FF.
    pub const fn standard(raw: u16) -> Option<Self> {
        if raw <= MAX_STANDARD_ID {
            Some(Self {
                raw: raw as u32,
                extended: false,
            })
        } else {
            None
        }
    }

    /// A 29-bit identifier; `None` above 0x1FFFFFFF.
    pub const fn extended(raw: u32) -> Option<Self> {
        if raw <= MAX_EXTENDED_ID {
            Some(Self {
                raw,
                extended: true,
            })
        } else {
            None
        }
    }

    /// The identifier's number.
    pub const fn raw(self) -> u32 {
        self.raw
    }

    /// Whether it is a 29-bit identifier.
    pub const fn is_extended(self) -> bool {
        self.extended
    }
}

impl fmt::Debug for CanId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}

/// As candump writes it: three hex digits for a standard ID, eight for an extended one.
impl fmt::Display for CanId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.extended {
            write!(f, "{:08X}", self.raw)
        } else {
            write!(f, "{:03X}", self.raw)
        }
    }
}

/// A CAN data frame: classic (0-8 data bytes) or FD (up to 64), with a standard or extended
/// identifier.
///
/// Plain data (`Copy`, no heap) so that the real-time loop can move frames without allocating.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Frame {
    id: CanId,
    fd: bool,
    brs: bool,
    len: u8,
    data: [u8; FD_MAX_LEN],
}

/// Why a frame could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// The identifier does not fit in 11 (or, extended, 29) bits.
    #[error("CAN ID 0x{0:X} does not fit (standard IDs go to 0x7FF, extended ones to 0x1FFFFFFF)")]
    IdOutOfRange(u32),
    /// More data bytes than the frame format carries.
    #[error("a {} frame carries at most {} data bytes, got {got}", if *fd { "CAN FD" } else { "classic CAN" }, if *fd { FD_MAX_LEN } else { CLASSIC_MAX_LEN })]
    TooLong {
        /// Whether the frame is CAN FD.
        fd: bool,
        /// The number of bytes given.
        got: usize,
    },
    /// A CAN FD frame length that no DLC code gives (9-11, 13-15, ...).
    #[error("a CAN FD frame cannot have {0} data bytes (0-8, 12, 16, 20, 24, 32, 48 or 64)")]
    BadFdLength(usize),
}

impl Frame {
    /// A classic frame with an 11-bit identifier and up to 8 data bytes.
    pub fn new(id: u32, data: &[u8]) -> Result<Self, FrameError> {
        let id = u16::try_from(id)
            .ok()
            .and_then(CanId::standard)
            .ok_or(FrameError::IdOutOfRange(id))?;
        Self::classic(id, data)
    }

    /// A classic frame with up to 8 data bytes.
    pub fn classic(id: CanId, data: &[u8]) -> Result<Self, FrameError> {
        if data.len() > CLASSIC_MAX_LEN {
            return Err(FrameError::TooLong {
                fd: false,
                got: data.len(),
            });
        }
        Ok(Self::build(id, false, false, data))
    }

    /// A CAN FD frame; its length must be one a DLC code gives. `brs`: the data phase is sent at
    /// the higher bit rate.
    pub fn fd(id: CanId, data: &[u8], brs: bool) -> Result<Self, FrameError> {
        if data.len() > FD_MAX_LEN {
            return Err(FrameError::TooLong {
                fd: true,
                got: data.len(),
            });
        }
        if !FD_LENGTHS.contains(&data.len()) {
            return Err(FrameError::BadFdLength(data.len()));
        }
        Ok(Self::build(id, true, brs, data))
    }

    fn build(id: CanId, fd: bool, brs: bool, data: &[u8]) -> Self {
        let mut bytes = [0u8; FD_MAX_LEN];
        bytes[..data.len()].copy_from_slice(data);
        Self {
            id,
            fd,
            brs,
            len: data.len() as u8,
            data: bytes,
        }
    }

    /// The identifier's number (see [`can_id`](Self::can_id) for whether it is extended).
    pub fn id(&self) -> u32 {
        self.id.raw
    }

    /// The identifier.
    pub fn can_id(&self) -> CanId {
        self.id
    }

    /// Whether the identifier is 29-bit.
    pub fn is_extended(&self) -> bool {
        self.id.extended
    }

    /// Whether this is a CAN FD frame.
    pub fn is_fd(&self) -> bool {
        self.fd
    }

    /// Whether a CAN FD frame's data phase uses the higher bit rate (false for classic frames).
    pub fn bitrate_switch(&self) -> bool {
        self.brs
    }

    /// The data bytes.
    pub fn data(&self) -> &[u8] {
        &self.data[..usize::from(self.len)]
    }

    /// The number of data bytes (0-8 classic, up to 64 FD).
    pub fn len(&self) -> usize {
        usize::from(self.len)
    }

    /// Whether the frame carries no data bytes.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

/// An empty classic frame with identifier 0.
impl Default for Frame {
    fn default() -> Self {
        Self::build(
            CanId {
                raw: 0,
                extended: false,
            },
            false,
            false,
            &[],
        )
    }
}

impl fmt::Debug for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}

/// candump's compact form: `123#DEADBEEF`, `12345678#00`, and for CAN FD `123##<flags>DATA`
/// (flags: 1 = bit-rate switch).
impl fmt::Display for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}#", self.id)?;
        if self.fd {
            write!(f, "#{:X}", u8::from(self.brs))?;
        }
        for b in self.data() {
            write!(f, "{b:02X}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_ids_and_lengths_that_do_not_fit() {
        assert_eq!(Frame::new(0x800, &[]), Err(FrameError::IdOutOfRange(0x800)));
        assert_eq!(
            Frame::new(0x100, &[0; 9]),
            Err(FrameError::TooLong { fd: false, got: 9 })
        );
        assert!(CanId::extended(0x2000_0000).is_none());
        let id = CanId::extended(0x1234_5678).unwrap();
        assert_eq!(
            Frame::fd(id, &[0; 9], false),
            Err(FrameError::BadFdLength(9))
        );
        assert_eq!(
            Frame::fd(id, &[0; 65], false),
            Err(FrameError::TooLong { fd: true, got: 65 })
        );
        assert_eq!(Frame::fd(id, &[0; 64], true).unwrap().len(), 64);
    }

    #[test]
    fn displays_as_candump() {
        let f = Frame::new(0x200, &[0xF6, 0xD7, 0x04]).unwrap();
        assert_eq!(f.to_string(), "200#F6D704");
        assert_eq!(f.len(), 3);
        let ext = Frame::classic(CanId::extended(0x18DA_F110).unwrap(), &[1]).unwrap();
        assert_eq!(ext.to_string(), "18DAF110#01");
        let fd = Frame::fd(CanId::standard(0x3A).unwrap(), &[0xAB; 12], true).unwrap();
        assert_eq!(fd.to_string(), format!("03A##1{}", "AB".repeat(12)));
    }

    #[test]
    fn standard_and_extended_ids_differ() {
        assert_ne!(CanId::standard(0x100), CanId::extended(0x100));
    }
}
