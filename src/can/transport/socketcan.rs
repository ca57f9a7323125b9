//! The kernel's SocketCAN, through the `socketcan` crate.

use std::io;

use socketcan::{
    CanDataFrame, CanFilter, CanFrame, CanSocket, EmbeddedFrame, Frame as _, Socket, SocketOptions,
    StandardId,
};

use super::{
    BusError, Counters, Event, IdFilter, Interface, MAX_SKIPPED_PER_RECV, NoCanReason, OpenError,
    Received, RecvError, SendError, Transport,
};
use crate::can::Frame;

/// `CAN_RAW_FILTER_MAX`: the most filters one raw socket takes; beyond it we filter in user space.
const KERNEL_FILTER_MAX: usize = 512;
/// Match the 11-bit ID and require a standard (not extended) data (not remote) frame.
const STANDARD_DATA_MASK: u32 = libc::CAN_SFF_MASK | libc::CAN_EFF_FLAG | libc::CAN_RTR_FLAG;

/// A raw SocketCAN socket in non-blocking mode, with kernel ID filters and error frames enabled.
#[derive(Debug)]
pub struct SocketCan {
    sock: CanSocket,
    filter: IdFilter,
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
        let sock = CanSocket::open(channel).map_err(|e| match e.raw_os_error() {
            Some(errno @ (libc::ENODEV | libc::EAFNOSUPPORT)) => OpenError::NoCan {
                channel: channel.to_owned(),
                errno,
                reason: no_can_reason(channel),
            },
            _ => io_err(e),
        })?;
        sock.set_nonblocking(true).map_err(io_err)?;
        if !filter.is_all() {
            let ids: Vec<CanFilter> = filter
                .ids()
                .map(|id| CanFilter::new(u32::from(id), STANDARD_DATA_MASK))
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
            filter: *filter,
            counters: Counters::default(),
        })
    }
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
                // A datagram of the wrong size (a CAN FD frame, say) is not a classic frame.
                Err(e) if e.kind() == io::ErrorKind::InvalidData => {
                    self.counters.malformed += 1;
                    continue;
                }
                Err(e) => {
                    self.counters.io_errors += 1;
                    return Err(RecvError(e));
                }
            };
            let event = match frame {
                CanFrame::Data(d) if !d.is_extended() && self.filter.contains(d.raw_id()) => {
                    match Frame::new(d.raw_id(), d.data()) {
                        Ok(f) => {
                            self.counters.frames_in += 1;
                            Event::Frame(f)
                        }
                        Err(_) => {
                            self.counters.malformed += 1;
                            continue;
                        }
                    }
                }
                CanFrame::Data(_) | CanFrame::Remote(_) => {
                    self.counters.ignored += 1;
                    continue;
                }
                CanFrame::Error(e) => {
                    let mut data = [0u8; 8];
                    let n = e.data().len().min(8);
                    data[..n].copy_from_slice(&e.data()[..n]);
                    let err = BusError {
                        class: e.error_bits(),
                        data,
                    };
                    self.counters.count_error(&err);
                    Event::Error(err)
                }
            };
            return Ok(Some(Received {
                event,
                timestamp: ts.socket,
            }));
        }
        Ok(None)
    }

    fn send(&mut self, frame: &Frame) -> Result<(), SendError> {
        let data =
            StandardId::new(frame.id() as u16).and_then(|id| CanDataFrame::new(id, frame.data()));
        let Some(data) = data else {
            // Frame guarantees an 11-bit ID and at most 8 bytes, so this is unreachable; still
            // no panic on the loop path.
            self.counters.malformed += 1;
            return Err(SendError::Io(io::ErrorKind::InvalidInput.into()));
        };
        let result = self.sock.write_frame(&data);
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
