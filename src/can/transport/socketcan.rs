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
//!
//! Receiving is our own `recvmsg` (nix) on the socket, into a buffer and a control-message
//! buffer allocated when the socket is opened: the crate's `read_frame_with_timestamps` gives
//! the timestamp but not the `SO_RXQ_OVFL` drop count. Each frame carries the kernel's receive
//! timestamp (SO_TIMESTAMPNS) converted to `CLOCK_MONOTONIC` ([`ArrivalClock`]); the increments
//! of the kernel's drop count (frames lost on a full receive queue) are counted in
//! [`Counters::rx_overflow_drops`]. The receive buffer asked for is the udp transport's
//! (`RECV_BUFFER_BYTES`, 8 MiB; SO_RCVBUFFORCE where allowed, else SO_RCVBUF within
//! `net.core.rmem_max`); [`Counters::rx_buffer_bytes`] says what the kernel granted.

use std::io;
use std::os::fd::AsRawFd;
use std::time::SystemTime;

use nix::sys::socket::{MsgFlags, recvmsg, setsockopt, sockopt};
use socketcan::{
    CanDataFrame, CanFdFrame, CanFdSocket, CanFilter, EmbeddedFrame, ExtendedId, Id, Socket,
    SocketOptions, StandardId,
};

use super::recv_meta;
use super::{
    ArrivalClock, BusError, Counters, Event, IdFilter, Interface, NoCanReason, OpenError, Received,
    RecvError, SendError, Transport,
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
    /// One `struct canfd_frame` (CANFD_MTU bytes; a classic frame fills the first CAN_MTU).
    buf: [u8; CANFD_MTU],
    cmsg_buf: Vec<u8>,
    arrival: ArrivalClock,
    /// The kernel's cumulative drop count as last seen (SO_RXQ_OVFL).
    kernel_drops: u32,
}

/// `sizeof(struct can_frame)`.
const CAN_MTU: usize = 16;
/// `sizeof(struct canfd_frame)`.
const CANFD_MTU: usize = 72;
/// `CANFD_BRS` in `canfd_frame.flags`.
const CANFD_BRS: u8 = 0x01;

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
        setsockopt(&sock, sockopt::RxqOvfl, &1).map_err(|e| io_err(e.into()))?;
        // As large a receive buffer as the udp transport's: a plant stall of a few hundred ms
        // on a busy bus loses nothing (SO_RCVBUFFORCE where allowed, else within rmem_max).
        let bytes = super::udp_multicast::RECV_BUFFER_BYTES;
        if setsockopt(&sock, sockopt::RcvBufForce, &bytes).is_err() {
            setsockopt(&sock, sockopt::RcvBuf, &bytes).map_err(|e| io_err(e.into()))?;
        }
        let rcvbuf = nix::sys::socket::getsockopt(&sock, sockopt::RcvBuf).unwrap_or(0);
        Ok(Self {
            sock,
            filter: filter.clone(),
            mtu: interface_mtu(channel),
            counters: Counters {
                rx_buffer_bytes: rcvbuf as u64,
                ..Counters::default()
            },
            buf: [0; CANFD_MTU],
            cmsg_buf: nix::cmsg_space!(nix::sys::time::TimeSpec, u32),
            arrival: ArrivalClock::new(),
            kernel_drops: 0,
        })
    }

    /// Sets the socket's receive buffer (`SO_RCVBUF`; the kernel doubles the request and keeps
    /// it within `net.core.rmem_max` and its minimum) and returns what it granted, bytes.
    pub fn set_recv_buffer(&mut self, bytes: usize) -> io::Result<usize> {
        setsockopt(&self.sock, sockopt::RcvBuf, &bytes)?;
        let granted = nix::sys::socket::getsockopt(&self.sock, sockopt::RcvBuf)?;
        self.counters.rx_buffer_bytes = granted as u64;
        Ok(granted)
    }

    /// One `recvmsg`: the frame's length, and its timestamp if the kernel gave one.
    fn read_raw(&mut self) -> io::Result<(usize, Option<SystemTime>)> {
        let fd = self.sock.as_raw_fd();
        let mut iov = [io::IoSliceMut::new(&mut self.buf[..])];
        let msg = recvmsg::<()>(
            fd,
            &mut iov,
            Some(&mut self.cmsg_buf),
            MsgFlags::MSG_DONTWAIT,
        )?;
        let (timestamp, drops) = recv_meta::parse(&msg);
        recv_meta::count_drops(&mut self.counters, &mut self.kernel_drops, drops);
        let truncated = msg.flags.contains(MsgFlags::MSG_TRUNC);
        let n = msg.bytes;
        if truncated {
            return Err(io::ErrorKind::InvalidData.into());
        }
        Ok((n, timestamp))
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

/// What one datagram of a raw CAN socket holds.
#[derive(Debug, PartialEq)]
enum Kernel {
    Data(Frame),
    Remote,
    Error(BusError),
    /// Neither CAN_MTU nor CANFD_MTU long, or a length [`Frame`] cannot hold (no such data
    /// frame comes from the kernel: its lengths are checked there).
    Malformed,
}

/// Decodes a `struct can_frame` (CAN_MTU bytes) or `struct canfd_frame` (CANFD_MTU bytes), as
/// linux/can.h lays them out: `can_id` (native endian, with the EFF/RTR/ERR flags), the length,
/// the FD flags, two reserved bytes, the data from byte 8.
fn parse_kernel_frame(b: &[u8]) -> Kernel {
    let fd = match b.len() {
        CAN_MTU => false,
        CANFD_MTU => true,
        _ => return Kernel::Malformed,
    };
    let raw = u32::from_ne_bytes([b[0], b[1], b[2], b[3]]);
    let len = usize::from(b[4]);
    if raw & libc::CAN_ERR_FLAG != 0 {
        let mut data = [0u8; 8];
        data.copy_from_slice(&b[8..16]);
        return Kernel::Error(BusError {
            class: raw & libc::CAN_ERR_MASK,
            data,
        });
    }
    if raw & libc::CAN_RTR_FLAG != 0 {
        return Kernel::Remote;
    }
    let id = if raw & libc::CAN_EFF_FLAG != 0 {
        CanId::extended(raw & libc::CAN_EFF_MASK)
    } else {
        CanId::standard((raw & libc::CAN_SFF_MASK) as u16)
    };
    let Some(id) = id else {
        return Kernel::Malformed;
    };
    let frame = if fd {
        b.get(8..8 + len)
            .and_then(|d| Frame::fd(id, d, b[5] & CANFD_BRS != 0).ok())
    } else {
        b.get(8..8 + len.min(8))
            .and_then(|d| Frame::classic(id, d).ok())
    };
    frame.map_or(Kernel::Malformed, Kernel::Data)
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
    fn recv_within(&mut self, junk_budget: &mut u32) -> Result<Option<Received>, RecvError> {
        while *junk_budget > 0 {
            let (n, ts) = match self.read_raw() {
                Ok(r) => r,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(None),
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {
                    *junk_budget -= 1;
                    continue;
                }
                // Truncated: longer than CANFD_MTU (CAN XL, say).
                Err(e) if e.kind() == io::ErrorKind::InvalidData => {
                    self.counters.malformed += 1;
                    *junk_budget -= 1;
                    continue;
                }
                Err(e) => {
                    self.counters.io_errors += 1;
                    return Err(RecvError(e));
                }
            };
            let arrival_ns = self.arrival.arrival_ns(ts);
            match parse_kernel_frame(&self.buf[..n]) {
                Kernel::Data(f) if self.filter.contains(f.can_id()) => {
                    self.counters.frames_in += 1;
                    return Ok(Some(Received {
                        event: Event::Frame(f),
                        timestamp: ts,
                        arrival_ns,
                    }));
                }
                Kernel::Error(err) => {
                    self.counters.count_error(&err);
                    return Ok(Some(Received {
                        event: Event::Error(err),
                        timestamp: ts,
                        arrival_ns,
                    }));
                }
                Kernel::Data(_) | Kernel::Remote => self.counters.ignored += 1,
                Kernel::Malformed => self.counters.malformed += 1,
            }
            *junk_budget -= 1;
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

    fn kernel_bytes(can_id: u32, len: u8, flags: u8, data: &[u8], mtu: usize) -> Vec<u8> {
        let mut b = vec![0u8; mtu];
        b[..4].copy_from_slice(&can_id.to_ne_bytes());
        b[4] = len;
        b[5] = flags;
        b[8..8 + data.len()].copy_from_slice(data);
        b
    }

    #[test]
    fn parses_the_kernels_frame_layouts() {
        let f = parse_kernel_frame(&kernel_bytes(0x123, 3, 0, &[1, 2, 3], CAN_MTU));
        assert_eq!(f, Kernel::Data(Frame::new(0x123, &[1, 2, 3]).unwrap()));
        let ext = 0x1ABC_DEF0 | libc::CAN_EFF_FLAG;
        let data: Vec<u8> = (0..64).collect();
        let Kernel::Data(fd) =
            parse_kernel_frame(&kernel_bytes(ext, 64, CANFD_BRS, &data, CANFD_MTU))
        else {
            panic!("FD frame");
        };
        assert!(fd.is_fd() && fd.bitrate_switch() && fd.can_id().is_extended());
        assert_eq!(fd.data(), &data[..]);
        assert_eq!(
            parse_kernel_frame(&kernel_bytes(0x10 | libc::CAN_RTR_FLAG, 0, 0, &[], CAN_MTU)),
            Kernel::Remote
        );
        let Kernel::Error(e) = parse_kernel_frame(&kernel_bytes(
            0x004 | libc::CAN_ERR_FLAG,
            8,
            0,
            &[0, 4, 0, 0, 0, 0, 0, 0],
            CAN_MTU,
        )) else {
            panic!("error frame");
        };
        assert_eq!((e.class, e.data[1]), (0x004, 4));
        assert_eq!(parse_kernel_frame(&[0u8; 20]), Kernel::Malformed);
        // An FD length that is not one of the FD lengths.
        assert_eq!(
            parse_kernel_frame(&kernel_bytes(0x1, 9, 0, &[0; 9], CANFD_MTU)),
            Kernel::Malformed
        );
    }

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
