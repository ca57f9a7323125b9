//! A classic CAN data frame with an 11-bit identifier, independent of any socket.

use std::fmt;

/// Largest 11-bit standard identifier.
pub const MAX_STANDARD_ID: u16 = 0x7FF;

/// A classic CAN data frame: 11-bit identifier, 0-8 data bytes.
///
/// Plain data (`Copy`, no heap) so that the real-time loop can move frames without allocating.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Frame {
    id: u16,
    len: u8,
    data: [u8; 8],
}

/// Why a frame could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// The identifier does not fit in 11 bits.
    #[error("CAN ID 0x{0:X} is not an 11-bit standard identifier (max 0x7FF)")]
    IdOutOfRange(u32),
    /// More than 8 data bytes.
    #[error("classic CAN carries at most 8 data bytes, got {0}")]
    TooLong(usize),
}

impl Frame {
    /// Builds a frame from an identifier and up to 8 data bytes.
    pub fn new(id: u32, data: &[u8]) -> Result<Self, FrameError> {
        if id > u32::from(MAX_STANDARD_ID) {
            return Err(FrameError::IdOutOfRange(id));
        }
        if data.len() > 8 {
            return Err(FrameError::TooLong(data.len()));
        }
        let mut bytes = [0u8; 8];
        bytes[..data.len()].copy_from_slice(data);
        Ok(Self {
            id: id as u16,
            len: data.len() as u8,
            data: bytes,
        })
    }

    /// The 11-bit identifier.
    pub fn id(&self) -> u16 {
        self.id
    }

    /// The data bytes (length = DLC).
    pub fn data(&self) -> &[u8] {
        &self.data[..usize::from(self.len)]
    }

    /// Data length code: the number of data bytes, 0-8.
    pub fn dlc(&self) -> usize {
        usize::from(self.len)
    }
}

impl fmt::Debug for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}

/// candump's compact form: `123#DEADBEEF`.
impl fmt::Display for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:03X}#", self.id)?;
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
    fn rejects_extended_ids_and_long_payloads() {
        assert_eq!(Frame::new(0x800, &[]), Err(FrameError::IdOutOfRange(0x800)));
        assert_eq!(Frame::new(0x100, &[0; 9]), Err(FrameError::TooLong(9)));
    }

    #[test]
    fn displays_as_candump() {
        let f = Frame::new(0x200, &[0xF6, 0xD7, 0x04]).unwrap();
        assert_eq!(f.to_string(), "200#F6D704");
        assert_eq!(f.dlc(), 3);
    }
}
