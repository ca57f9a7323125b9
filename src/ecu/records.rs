//! What the ECU keeps of a session: the frames it logs and its frame and fault counts.

use std::time::{SystemTime, UNIX_EPOCH};

use crate::bus::FaultBits;
use crate::can::Frame;

/// What the ECU logs: every frame with its CLOCK_REALTIME time, ns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EcuLog {
    /// A frame the ECU received (its receive timestamp).
    In(u64, Frame),
    /// A frame the ECU sent (the time just before sending).
    Out(u64, Frame),
}

/// Frame and fault counts of a session.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct EcuCounters {
    /// Frames sent per input message of the profile.
    pub sent: Vec<u64>,
    /// Frames received and decoded per output message of the profile.
    pub received: Vec<u64>,
    /// Frames that did not decode (bad checksum, length, range) or had an unknown identifier.
    pub bad_frames: u64,
    /// `send` calls that failed (a full queue among them).
    pub send_errors: u64,
    /// `recv` calls that failed.
    pub recv_errors: u64,
    /// Error frames the bus reported.
    pub error_frames: u64,
    /// Fault bits in the status frames received during the run.
    pub plant_faults: FaultBits,
    /// Overruns the plant reported in its status frames during the run.
    pub plant_overruns: u64,
}

/// CLOCK_REALTIME of `t`, ns.
pub(super) fn realtime_ns(t: SystemTime) -> u64 {
    t.duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}
