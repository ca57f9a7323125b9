//! The fault bits of `PLANT_STATUS` and `PLANT_HEALTH`.

use std::fmt;
use std::ops::{BitOr, BitOrAssign};

/// A set of plant faults, one bit each; on the wire each is a 1-bit signal of `PLANT_STATUS`.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct FaultBits(u32);

impl FaultBits {
    /// No fault.
    pub const NONE: Self = Self(0);
    /// A required command was not received for its timeout.
    pub const COMMAND_TIMEOUT: Self = Self(1 << 0);
    /// A protected command had a wrong checksum.
    pub const BAD_CHECKSUM: Self = Self(1 << 1);
    /// A protected command's counter stepped by more than one.
    pub const COUNTER_JUMP: Self = Self(1 << 2);
    /// A protected command repeated its counter.
    pub const COUNTER_FROZEN: Self = Self(1 << 3);
    /// A command carried a value outside its DBC range.
    pub const OUT_OF_RANGE: Self = Self(1 << 4);
    /// A command had the wrong number of data bytes.
    pub const BAD_DLC: Self = Self(1 << 5);
    /// A frame with an identifier the plant does not read reached it.
    pub const UNKNOWN_ID: Self = Self(1 << 6);
    /// A command arrived faster than its flood limit; the excess was dropped.
    pub const FLOOD: Self = Self(1 << 7);
    /// The transport reported an error frame.
    pub const ERROR_FRAME: Self = Self(1 << 8);
    /// A wheel load reached zero.
    pub const WHEEL_LIFT_OFF: Self = Self(1 << 9);
    /// The roll angle passed the rollover threshold.
    pub const ROLLOVER: Self = Self(1 << 10);
    /// The model state became NaN or infinite.
    pub const NON_FINITE_STATE: Self = Self(1 << 11);
    /// The plant could not keep model time locked to wall time: after a late wake-up more steps
    /// were overdue than the catch-up bound, so some were skipped (a re-anchoring).
    pub const REAL_TIME_VIOLATION: Self = Self(1 << 12);
    /// A frame with one of the plant's own output identifiers arrived that the plant did not
    /// send: another node (a second plant?) publishes on the plant's identifiers.
    pub const BUS_CONFLICT: Self = Self(1 << 13);
    /// Writing a log (CSV, candump, recording) failed; the run goes on without that log.
    pub const LOG_WRITE_ERROR: Self = Self(1 << 14);
    /// The interface went away, went down or the controller went bus-off; the plant keeps its
    /// loop and retries.
    pub const BUS_LOST: Self = Self(1 << 15);
    /// The kernel dropped received frames because the socket's receive queue was full
    /// (`SO_RXQ_OVFL`): frames lost before the plant could read them, not the ECU's fault.
    pub const RX_OVERFLOW: Self = Self(1 << 16);
    /// A fault injected on purpose (a test campaign's schedule) was active.
    pub const INJECTED_FAULT: Self = Self(1 << 17);
    /// One of the ECU's own messages (`[ecu]` of the bus profile) was missing for its timeout.
    pub const ECU_MESSAGE_MISSING: Self = Self(1 << 18);
    /// A frame of one of the ECU's own messages was rejected (length, checksum, counter, flood).
    pub const ECU_MESSAGE_INVALID: Self = Self(1 << 19);

    /// Every fault with the name of its `PLANT_STATUS` signal.
    pub const NAMED: [(Self, &'static str); 20] = [
        (Self::COMMAND_TIMEOUT, "CommandTimeout"),
        (Self::BAD_CHECKSUM, "BadChecksum"),
        (Self::COUNTER_JUMP, "CounterJump"),
        (Self::COUNTER_FROZEN, "CounterFrozen"),
        (Self::OUT_OF_RANGE, "OutOfRange"),
        (Self::BAD_DLC, "BadDlc"),
        (Self::UNKNOWN_ID, "UnknownId"),
        (Self::FLOOD, "Flood"),
        (Self::ERROR_FRAME, "ErrorFrame"),
        (Self::WHEEL_LIFT_OFF, "WheelLiftOff"),
        (Self::ROLLOVER, "Rollover"),
        (Self::NON_FINITE_STATE, "NonFiniteState"),
        (Self::REAL_TIME_VIOLATION, "RealTimeViolation"),
        (Self::BUS_CONFLICT, "BusConflict"),
        (Self::LOG_WRITE_ERROR, "LogWriteError"),
        (Self::BUS_LOST, "BusLost"),
        (Self::RX_OVERFLOW, "RxOverflow"),
        (Self::INJECTED_FAULT, "InjectedFault"),
        (Self::ECU_MESSAGE_MISSING, "EcuMessageMissing"),
        (Self::ECU_MESSAGE_INVALID, "EcuMessageInvalid"),
    ];

    /// Every bit that names a fault.
    pub const ALL_BITS: u32 = (1 << Self::NAMED.len()) - 1;

    /// The bits as an integer (bit positions are rollplant's, not the DBC's).
    pub fn bits(self) -> u32 {
        self.0
    }

    /// Builds a set from an integer, dropping bits that name no fault.
    pub fn from_bits(bits: u32) -> Self {
        Self(bits & Self::ALL_BITS)
    }

    /// Whether every bit of `other` is set.
    pub fn contains(self, other: Self) -> bool {
        self.0 & other.0 == other.0
    }

    /// Whether no bit is set.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Sets the bits of `other`.
    pub fn insert(&mut self, other: Self) {
        self.0 |= other.0;
    }
}

impl BitOr for FaultBits {
    type Output = Self;
    fn bitor(self, rhs: Self) -> Self {
        Self(self.0 | rhs.0)
    }
}

impl BitOrAssign for FaultBits {
    fn bitor_assign(&mut self, rhs: Self) {
        self.0 |= rhs.0;
    }
}

impl FaultBits {
    /// The DBC signal names of the set bits, in bit order.
    pub fn names(self) -> Vec<String> {
        Self::NAMED
            .iter()
            .filter(|(b, _)| self.contains(*b))
            .map(|(_, name)| (*name).to_owned())
            .collect()
    }
}

/// The DBC signal names of the set bits, `|`-separated (`-` when empty).
impl fmt::Debug for FaultBits {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_empty() {
            return f.write_str("-");
        }
        let mut first = true;
        for (bit, name) in Self::NAMED {
            if self.contains(bit) {
                if !first {
                    f.write_str("|")?;
                }
                f.write_str(name)?;
                first = false;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_operations_and_names() {
        let mut f = FaultBits::NONE;
        assert!(f.is_empty());
        f |= FaultBits::FLOOD;
        f.insert(FaultBits::ROLLOVER);
        assert!(f.contains(FaultBits::FLOOD | FaultBits::ROLLOVER));
        assert!(!f.contains(FaultBits::BAD_DLC));
        assert_eq!(format!("{f:?}"), "Flood|Rollover");
        assert_eq!(FaultBits::from_bits(u32::MAX).bits(), 0xF_FFFF);
        let all = FaultBits::NAMED
            .iter()
            .fold(FaultBits::NONE, |a, (b, _)| a | *b);
        assert_eq!(all.bits(), 0xF_FFFF);
    }
}
