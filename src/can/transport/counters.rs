//! What a transport counts, and error frames by kind.
//!
//! The class bits are `socketcan::errors`' (`CAN_ERR_*`, linux/can/error.h). Counting by kind
//! tests those bits and nothing else, so it never allocates; [`BusError::decode`] gives the
//! crate's full decoding (causes with their details) for reports, off the real-time thread: it
//! may allocate, because `socketcan::errors::CanError` keeps two causes inline and spills to the
//! heap for a frame reporting three or more (a bus error with a protocol violation and no ACK,
//! say), so it cannot run per frame in the loop.

use socketcan::errors::{
    CAN_ERR_ACK, CAN_ERR_BUSERROR, CAN_ERR_BUSOFF, CAN_ERR_CNT, CAN_ERR_CRTL, CAN_ERR_LOSTARB,
    CAN_ERR_PROT, CAN_ERR_RESTARTED, CAN_ERR_TRX, CAN_ERR_TX_TIMEOUT, CanError,
};

/// Kinds of bus error, as the class bits of a SocketCAN error frame's ID (linux/can/error.h).
///
/// python-can carries the same bits in the `arbitration_id` of an error frame, so the
/// `udp_multicast` transport reports them the same way.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ErrorKind {
    /// TX timeout (by netdevice driver).
    TxTimeout,
    /// Lost arbitration.
    LostArbitration,
    /// Controller problems (error warning or passive, RX/TX overflow).
    Controller,
    /// Protocol violations (bit, form, stuff errors).
    Protocol,
    /// Transceiver status (wiring faults).
    Transceiver,
    /// No acknowledge on transmission.
    NoAck,
    /// The controller went bus-off.
    BusOff,
    /// Bus error (may flood).
    BusError,
    /// The controller restarted.
    Restarted,
    /// An error frame with none of the class bits above set (`CAN_ERR_CNT`, the error counters,
    /// comes with a controller problem and is not a kind of its own).
    Other,
}

impl ErrorKind {
    /// Number of kinds, the length of [`Counters::error_kinds`].
    pub const COUNT: usize = 10;

    /// All kinds, in the order of [`Counters::error_kinds`].
    pub const ALL: [ErrorKind; ErrorKind::COUNT] = [
        ErrorKind::TxTimeout,
        ErrorKind::LostArbitration,
        ErrorKind::Controller,
        ErrorKind::Protocol,
        ErrorKind::Transceiver,
        ErrorKind::NoAck,
        ErrorKind::BusOff,
        ErrorKind::BusError,
        ErrorKind::Restarted,
        ErrorKind::Other,
    ];

    /// The class bit in the error frame's ID (`CAN_ERR_*`); 0 for [`ErrorKind::Other`].
    pub fn class_bit(self) -> u32 {
        match self {
            ErrorKind::TxTimeout => CAN_ERR_TX_TIMEOUT,
            ErrorKind::LostArbitration => CAN_ERR_LOSTARB,
            ErrorKind::Controller => CAN_ERR_CRTL,
            ErrorKind::Protocol => CAN_ERR_PROT,
            ErrorKind::Transceiver => CAN_ERR_TRX,
            ErrorKind::NoAck => CAN_ERR_ACK,
            ErrorKind::BusOff => CAN_ERR_BUSOFF,
            ErrorKind::BusError => CAN_ERR_BUSERROR,
            ErrorKind::Restarted => CAN_ERR_RESTARTED,
            ErrorKind::Other => 0,
        }
    }
}

/// An error frame: the class bits of its ID and its 8 data bytes (details per class).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BusError {
    /// `can_id & CAN_ERR_MASK`: which classes of error this frame reports.
    pub class: u32,
    /// Class-specific details (controller state, protocol error location, ...).
    pub data: [u8; 8],
}

impl BusError {
    /// Whether this error frame reports `kind`.
    pub fn is(&self, kind: ErrorKind) -> bool {
        match kind {
            ErrorKind::Other => self.class & KNOWN_CLASSES == 0,
            k => self.class & k.class_bit() != 0,
        }
    }

    /// What `socketcan::errors` makes of the frame: every cause with its details (controller
    /// state, protocol violation and location, transceiver fault, error counters). May allocate
    /// (see the module doc): for reports, not for the loop.
    pub fn decode(&self) -> CanError {
        match socketcan::CanErrorFrame::new_error(self.class, &self.data) {
            Ok(frame) => frame.into_error(),
            // Only a class above CAN_ERR_MASK is refused, which no transport hands out.
            Err(_) => CanError::new(socketcan::errors::ErrorCause::Unknown(self.class)),
        }
    }
}

/// The class bits that name an [`ErrorKind`] other than `Other`.
const KNOWN_CLASSES: u32 = CAN_ERR_TX_TIMEOUT
    | CAN_ERR_LOSTARB
    | CAN_ERR_CRTL
    | CAN_ERR_PROT
    | CAN_ERR_TRX
    | CAN_ERR_ACK
    | CAN_ERR_BUSOFF
    | CAN_ERR_BUSERROR
    | CAN_ERR_RESTARTED;

// CAN_ERR_CNT is known to the crate but is not a kind: it rides along with CAN_ERR_CRTL.
const _: () = assert!(CAN_ERR_CNT & KNOWN_CLASSES == 0);

/// What went in and out of a transport; plain numbers, copied out by [`super::Transport::counters`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Counters {
    /// Data frames handed to the caller.
    pub frames_in: u64,
    /// Frames accepted for sending.
    pub frames_out: u64,
    /// Error frames received (each counted once, whatever its kinds).
    pub error_frames: u64,
    /// Error frames by [`ErrorKind`], indexed like [`ErrorKind::ALL`]; one frame can count in
    /// several kinds.
    pub error_kinds: [u64; ErrorKind::COUNT],
    /// Frames dropped on send because the queue was full (ENOBUFS or EAGAIN from the kernel).
    pub queue_full_drops: u64,
    /// Frames lost before this endpoint read them because its receive queue was full (the
    /// virtual bus).
    pub rx_overruns: u64,
    /// Frames or datagrams the kernel dropped because this socket's receive queue was full
    /// (socketcan, udp_multicast: the increments of the `SO_RXQ_OVFL` count that comes with
    /// each received item, so drops show once the next item is read).
    pub rx_overflow_drops: u64,
    /// The socket's receive buffer as the kernel granted it, bytes (`SO_RCVBUF` read back; 0
    /// where there is none, the virtual bus).
    pub rx_buffer_bytes: u64,
    /// Input not for the plant: IDs outside the filter, remote frames.
    pub ignored: u64,
    /// Our own datagrams coming back (udp_multicast loops them back to the sender).
    pub own_echoes: u64,
    /// Input that could not be decoded (bad msgpack, DLC not matching the data, ...).
    pub malformed: u64,
    /// Receive or send calls that failed for another reason (interface down, ...).
    pub io_errors: u64,
    /// CAN FD frames not sent because the interface carries classic CAN only (a SocketCAN
    /// interface whose MTU is 16, not 72); each also returned [`super::SendError::FdUnsupported`].
    pub fd_unsupported: u64,
}

impl Counters {
    /// Counts the outcome of one send call: sent, dropped on a full queue (ENOBUFS, which is
    /// what a full SocketCAN TX queue gives and `should_retry()` does not cover, or EAGAIN, a
    /// full socket buffer: either way drop and count, never spin in the loop), or failed.
    pub(crate) fn count_send<T>(
        &mut self,
        result: std::io::Result<T>,
    ) -> Result<(), super::SendError> {
        match result {
            Ok(_) => {
                self.frames_out += 1;
                Ok(())
            }
            Err(e)
                if e.raw_os_error() == Some(libc::ENOBUFS)
                    || e.kind() == std::io::ErrorKind::WouldBlock =>
            {
                self.queue_full_drops += 1;
                Err(super::SendError::QueueFull)
            }
            Err(e) => {
                self.io_errors += 1;
                Err(super::SendError::Io(e))
            }
        }
    }

    /// Error frames of one kind.
    pub fn errors_of(&self, kind: ErrorKind) -> u64 {
        self.error_kinds[kind as usize]
    }

    pub(crate) fn count_error(&mut self, e: &BusError) {
        self.error_frames += 1;
        for k in ErrorKind::ALL {
            if e.is(k) {
                self.error_kinds[k as usize] += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn class_bits_match_linux_can_error_h() {
        assert_eq!(ErrorKind::TxTimeout.class_bit(), 0x001);
        assert_eq!(ErrorKind::Controller.class_bit(), 0x004);
        assert_eq!(ErrorKind::NoAck.class_bit(), 0x020);
        assert_eq!(ErrorKind::BusOff.class_bit(), 0x040);
        assert_eq!(ErrorKind::Restarted.class_bit(), 0x100);
    }

    #[test]
    fn one_frame_counts_in_each_of_its_kinds() {
        let mut c = Counters::default();
        c.count_error(&BusError {
            class: 0x004 | 0x040,
            data: [0; 8],
        });
        c.count_error(&BusError {
            class: 0x1000_0000,
            data: [0; 8],
        });
        assert_eq!(c.error_frames, 2);
        assert_eq!(c.errors_of(ErrorKind::Controller), 1);
        assert_eq!(c.errors_of(ErrorKind::BusOff), 1);
        assert_eq!(c.errors_of(ErrorKind::Other), 1);
        assert_eq!(c.errors_of(ErrorKind::NoAck), 0);
    }

    #[test]
    fn decode_gives_socketcan_errors_view() {
        use socketcan::errors::{ControllerProblems, ErrorCause};
        // CAN_ERR_CRTL | CAN_ERR_CNT with data[1] = RX_WARNING | TX_WARNING, counters 96 / 97:
        // what the kernel's can_change_state() sends on a warning transition.
        let e = BusError {
            class: 0x004 | 0x200,
            data: [0, 0x0C, 0, 0, 0, 0, 96, 97],
        };
        let mut c = Counters::default();
        c.count_error(&e);
        assert_eq!(c.errors_of(ErrorKind::Controller), 1);
        assert_eq!(c.errors_of(ErrorKind::Other), 0);
        let d = e.decode();
        assert_eq!(
            d.controller(),
            Some(ControllerProblems::RX_WARNING | ControllerProblems::TX_WARNING)
        );
        assert_eq!(d.counters(), Some((96, 97)));
        assert_eq!(d.len(), 2);
        let unknown = BusError {
            class: 0x1000_0000,
            data: [0; 8],
        }
        .decode();
        assert_eq!(*unknown.first(), ErrorCause::Unknown(0x1000_0000));
    }
}
