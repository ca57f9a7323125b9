//! The kernel's SocketCAN, through the `socketcan` crate's CAN FD socket.
//!
//! One `CanFdSocket` (`CAN_RAW_FD_FRAMES` on) reads and writes classic frames and CAN FD frames
//! (up to 64 bytes), with standard or extended IDs. An FD frame can only be sent on an interface
//! whose MTU is 72 (vcan takes `ip link set vcan0 mtu 72`; a classic controller cannot): the
//! kernel refuses it with EINVAL otherwise, which is counted and returned as
//! [`SendError::FdUnsupported`]. The interface's MTU does not matter for receiving: a classic
//! interface simply delivers no FD frames.
//!
//! Kernel filters pass exactly the filter's IDs, each with its kind (`CAN_EFF_FLAG` in the
//! filter's ID and mask) and only as data frames (`CAN_RTR_FLAG` in the mask); more than 512 IDs
//! fall back to filtering here. Error frames are enabled and counted by kind from their
//! `socketcan::errors` class bits ([`BusError`], which also decodes them with the crate for
//! reports). The error state indicator of a received FD frame is not kept.

use std::io;

use socketcan::{
    CanAnyFrame, CanDataFrame, CanFdFrame, CanFdSocket, CanFilter, EmbeddedFrame, ExtendedId, Id,
    Socket, SocketOptions, StandardId,
};

use super::{
    BusError, Counters, Event, IdFilter, Interface, MAX_SKIPPED_PER_RECV, NoCanReason, OpenError,
    Received, RecvError, SendError, Transport,
};
use crate::can::{CanId, Frame};

/// `CAN_RAW_FILTER_MAX`: the most filters one raw socket takes; beyond it we filter in user space.
const KERNEL_FILTER_MAX: usize = 512;
/// Match the 11-bit ID and require a standard (not extended) data (not remote) frame.
const STANDARD_DATA_MASK: u32 = libc::CAN_SFF_MASK | libc::CAN_EFF_FLAG | libc::CAN_RTR_FLAG;
/// Match the 29-bit ID and require an extended data frame (the filter's ID carries CAN_EFF_FLAG).
const EXTENDED_DATA_MASK: u32 = libc::CAN_EFF_MASK | libc::CAN_EFF_FLAG | libc::CAN_RTR_FLAG;

/// The kernel filter that passes exactly data frames with this identifier (classic or FD: the
/// kernel applies the same filters to both).
fn kernel_filter(id: CanId) -> CanFilter {
    if id.is_extended() {
        CanFilter::new(id.raw() | libc::CAN_EFF_FLAG, EXTENDED_DATA_MASK)
    } else {
        CanFilter::new(id.raw(), STANDARD_DATA_MASK)
    }
}

/// A raw SocketCAN socket in CAN FD mode, non-blocking, with kernel ID filters and error frames
/// enabled.
#[derive(Debug)]
pub struct SocketCan {
    sock: CanFdSocket,
    filter: IdFilter,
    /// The interface's MTU when opened (16 classic, 72 CAN FD), for the FD send error.
    mtu: Option<u32>,
    counters: Counters,
}

impl SocketCan {
    /// Opens interface `channel` (`can0`, `vcan0`) and reads only the IDs in `filter`.
    pub fn open(channel: &str, filter: &IdFilter) -> Result<Self, OpenError> {
        let io_err = |source: io::Error| OpenError::Io {
            interface: Interface::Socketcan,
            channel: channel.to_owned(),
            source,
        };
        let sock = CanFdSocket::open(channel).map_err(|e| match e.raw_os_error() {
            Some(errno @ (libc::ENODEV | libc::EAFNOSUPPORT)) => OpenError::NoCan {
                channel: channel.to_owned(),
                errno,
                reason: no_can_reason(channel),
            },
            _ => io_err(e),
        })?;
        sock.set_nonblocking(true).map_err(io_err)?;
        if !filter.is_all() {
            // The list is bounded before it is collected: a filter of every standard ID
            // plus one extended one would otherwise walk 2^29 extended IDs.
            let ids: Vec<CanFilter> = filter
                .ids()
                .take(KERNEL_FILTER_MAX + 1)
                .map(kernel_filter)
                .collect();
            if ids.is_empty() {
                sock.set_filter_drop_all().map_err(io_err)?;
            } else if ids.len() <= KERNEL_FILTER_MAX {
                sock.set_filters(&ids).map_err(io_err)?;
            }
        }
        sock.set_error_filter_accept_all().map_err(io_err)?;
        sock.set_recv_timestamp(true).map_err(io_err)?;
        Ok(Self {
            sock,
            filter: filter.clone(),
            mtu: interface_mtu(channel),
            counters: Counters::default(),
        })
    }

    /// The interface's MTU as read when it was opened: 16 carries classic CAN only, 72 CAN FD too.
    pub fn mtu(&self) -> Option<u32> {
        self.mtu
    }
}

fn interface_mtu(channel: &str) -> Option<u32> {
    if channel.contains('/') {
        return None;
    }
    std::fs::read_to_string(
        std::path::Path::new("/sys/class/net")
            .join(channel)
            .join("mtu"),
    )
    .ok()?
    .trim()
    .parse()
    .ok()
}

/// Our frame from the kernel's, or `None` for what [`Frame`] cannot hold (no such data frame
/// comes from the kernel: its lengths are checked there).
fn from_kernel(id: Id, data: &[u8], fd: Option<bool>) -> Option<Frame> {
    let id = match id {
        Id::Standard(s) => CanId::standard(s.as_raw())?,
        Id::Extended(e) => CanId::extended(e.as_raw())?,
    };
    match fd {
        None => Frame::classic(id, data).ok(),
        Some(brs) => Frame::fd(id, data, brs).ok(),
    }
}

fn to_kernel_id(id: CanId) -> Option<Id> {
    Some(if id.is_extended() {
        Id::Extended(ExtendedId::new(id.raw())?)
    } else {
        Id::Standard(StandardId::new(id.raw() as u16)?)
    })
}

/// Tells "no CAN in this kernel" from "no such interface" from "not a CAN interface": the
/// crate reports ENODEV for the last two, and for the first too when the name does not exist.
fn no_can_reason(channel: &str) -> NoCanReason {
    // SAFETY: plain socket(2) call; the descriptor is closed right away.
    let fd = unsafe { libc::socket(libc::AF_CAN, libc::SOCK_RAW, libc::CAN_RAW) };
    if fd < 0 {
        if io::Error::last_os_error().raw_os_error() == Some(libc::EAFNOSUPPORT) {
            return NoCanReason::NoKernelCan;
        }
    } else {
        // SAFETY: fd is a descriptor we own.
        unsafe { libc::close(fd) };
    }
    let exists = !channel.contains('/')
        && std::path::Path::new("/sys/class/net")
            .join(channel)
            .exists();
    if exists {
        NoCanReason::NotCan
    } else {
        NoCanReason::NoSuchInterface
    }
}

impl Transport for SocketCan {
    fn recv(&mut self) -> Result<Option<Received>, RecvError> {
        for _ in 0..MAX_SKIPPED_PER_RECV {
            let (frame, ts) = match self.sock.read_frame_with_timestamps() {
                Ok(r) => r,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(None),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                // A datagram neither CAN_MTU nor CANFD_MTU long (CAN XL, say), or a truncated
                // control message.
                Err(e) if e.kind() == io::ErrorKind::InvalidData => {
                    self.counters.malformed += 1;
                    continue;
                }
                Err(e) => {
                    self.counters.io_errors += 1;
                    return Err(RecvError(e));
                }
            };
            let data = match &frame {
                CanAnyFrame::Normal(d) => from_kernel(d.id(), d.data(), None),
                // The error state indicator is not kept (Frame has no field for it).
                CanAnyFrame::Fd(d) => from_kernel(d.id(), d.data(), Some(d.is_brs())),
                CanAnyFrame::Remote(_) => {
                    self.counters.ignored += 1;
                    continue;
                }
                CanAnyFrame::Error(e) => {
                    let mut data = [0u8; 8];
                    let n = e.data().len().min(8);
                    data[..n].copy_from_slice(&e.data()[..n]);
                    let err = BusError {
                        class: e.error_bits(),
                        data,
                    };
                    self.counters.count_error(&err);
                    return Ok(Some(Received {
                        event: Event::Error(err),
                        timestamp: ts.socket,
                    }));
                }
            };
            let Some(f) = data else {
                self.counters.malformed += 1;
                continue;
            };
            if !self.filter.contains(f.can_id()) {
                self.counters.ignored += 1;
                continue;
            }
            self.counters.frames_in += 1;
            return Ok(Some(Received {
                event: Event::Frame(f),
                timestamp: ts.socket,
            }));
        }
        Ok(None)
    }

    fn send(&mut self, frame: &Frame) -> Result<(), SendError> {
        // Frame guarantees a valid ID and length, so the conversions cannot fail; still no
        // panic on the loop path.
        let Some(id) = to_kernel_id(frame.can_id()) else {
            self.counters.malformed += 1;
            return Err(SendError::Io(io::ErrorKind::InvalidInput.into()));
        };
        let result = if frame.is_fd() {
            let Some(mut fd) = CanFdFrame::new(id, frame.data()) else {
                self.counters.malformed += 1;
                return Err(SendError::Io(io::ErrorKind::InvalidInput.into()));
            };
            fd.set_brs(frame.bitrate_switch());
            match self.sock.write_frame(&fd) {
                // The kernel's answer to a CAN FD frame on an interface whose MTU is not 72.
                Err(e) if e.raw_os_error() == Some(libc::EINVAL) => {
                    self.counters.fd_unsupported += 1;
                    return Err(SendError::FdUnsupported { mtu: self.mtu });
                }
                r => r,
            }
        } else {
            let Some(classic) = CanDataFrame::new(id, frame.data()) else {
                self.counters.malformed += 1;
                return Err(SendError::Io(io::ErrorKind::InvalidInput.into()));
            };
            self.sock.write_frame(&classic)
        };
        self.counters.count_send(result)
    }

    fn counters(&self) -> Counters {
        self.counters
    }

    fn interface(&self) -> Interface {
        Interface::Socketcan
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs where kernel CAN is absent (these build machines): the error must say so plainly.
    /// Where CAN exists, the same path is checked for real by tests/kernel_can.rs.
    #[test]
    fn missing_interface_gives_the_no_can_error() {
        let err = SocketCan::open("rpnocan7", &IdFilter::all()).unwrap_err();
        let OpenError::NoCan { errno, reason, .. } = &err else {
            panic!("expected NoCan, got {err:?}");
        };
        assert!(*errno == libc::ENODEV || *errno == libc::EAFNOSUPPORT);
        let msg = err.to_string();
        assert!(msg.starts_with("no CAN here: "), "{msg}");
        assert!(msg.contains("ip link add dev vcan0 type vcan"), "{msg}");
        assert!(msg.contains("scripts/vm/kernel-can-tests.sh"), "{msg}");
        // SAFETY: plain socket(2); a descriptor we get is closed at once.
        let fd = unsafe { libc::socket(libc::AF_CAN, libc::SOCK_RAW, libc::CAN_RAW) };
        let kernel_has_can = fd >= 0;
        if kernel_has_can {
            // SAFETY: fd is ours.
            unsafe { libc::close(fd) };
        }
        if kernel_has_can {
            assert_eq!(*reason, NoCanReason::NoSuchInterface, "{msg}");
        } else {
            assert_eq!(*reason, NoCanReason::NoKernelCan, "{msg}");
            assert!(msg.contains("EAFNOSUPPORT, errno 97"), "{msg}");
        }
    }
}
