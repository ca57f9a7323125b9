//! Errors of the transports.

use std::io;

use super::Interface;

/// Why a transport could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// Not one of python-can's names that rollplant implements.
    #[error("unknown CAN interface {0:?}: expected one of socketcan, udp_multicast, virtual")]
    UnknownInterface(String),
    /// The interface needs a `--channel`.
    #[error("--interface {0} needs a --channel (for example --channel vcan0)")]
    ChannelRequired(Interface),
    /// No SocketCAN here: the kernel has no CAN (EAFNOSUPPORT, errno 97), or there is no such CAN
    /// interface (ENODEV, errno 19).
    #[error(
        "no CAN here: {}. On a Linux bench create a virtual bus with `sudo modprobe vcan && sudo ip link add dev vcan0 type vcan && sudo ip link set vcan0 up` and use --channel vcan0; on a machine without kernel CAN run the SocketCAN tests in a VM with scripts/vm/kernel-can-tests.sh, or use --interface udp_multicast",
        no_can_reason(*.reason, channel, *.errno)
    )]
    NoCan {
        /// The interface asked for.
        channel: String,
        /// The errno that said so (19 or 97).
        errno: i32,
        /// What is missing.
        reason: NoCanReason,
    },
    /// The `udp_multicast` channel is not a multicast group address.
    #[error(
        "udp_multicast channel {0:?} is not a multicast group: expected an IPv4 address in 224.0.0.0/4 (python-can's 239.74.163.2) or an IPv6 address in ff00::/8, optionally with :port"
    )]
    BadChannel(String),
    /// Any other failure of the operating system while opening.
    #[error("cannot open {interface} channel {channel:?}: {source}")]
    Io {
        /// The interface being opened.
        interface: Interface,
        /// Its channel.
        channel: String,
        /// What the OS said.
        #[source]
        source: io::Error,
    },
}

/// What is missing when SocketCAN cannot be opened.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NoCanReason {
    /// The kernel has no SocketCAN at all (`socket(AF_CAN)` fails with EAFNOSUPPORT).
    NoKernelCan,
    /// The kernel has CAN but there is no interface of that name.
    NoSuchInterface,
    /// The interface exists but is not a CAN device (`lo`, `eth0`).
    NotCan,
}

fn no_can_reason(reason: NoCanReason, channel: &str, errno: i32) -> String {
    match reason {
        NoCanReason::NoKernelCan => format!(
            "this kernel has no SocketCAN (socket(AF_CAN) fails with EAFNOSUPPORT, errno 97), so there is no CAN interface {channel:?} (errno {errno})"
        ),
        NoCanReason::NoSuchInterface => {
            format!("there is no CAN interface {channel:?} (ENODEV, errno {errno})")
        }
        NoCanReason::NotCan => format!(
            "interface {channel:?} exists but is not a CAN device (ENODEV, errno {errno}); `ip link show type vcan` and `ip link show type can` list the CAN ones"
        ),
    }
}

/// Why a frame was not sent. Both kinds are also counted in the transport's counters.
#[derive(Debug, thiserror::Error)]
pub enum SendError {
    /// The transmit queue is full (ENOBUFS, EAGAIN): the frame was dropped, nothing waited.
    #[error("transmit queue full: frame dropped")]
    QueueFull,
    /// A CAN FD frame on an interface that carries classic CAN only (the kernel refuses a CAN
    /// FD frame with EINVAL unless the interface's MTU is 72): the frame was dropped. Counted in
    /// [`super::Counters::fd_unsupported`].
    #[error(
        "CAN FD frame not sent: the interface carries classic CAN only ({}); CAN FD needs a controller that supports it and MTU 72 (`ip link set DEV mtu 72` while it is down)",
        mtu_text(*.mtu)
    )]
    FdUnsupported {
        /// The interface's MTU as read when the transport was opened, if it could be read
        /// (16 for classic CAN).
        mtu: Option<u32>,
    },
    /// Another failure (interface down, ...): the frame was dropped.
    #[error("send failed: {0}")]
    Io(#[source] io::Error),
}

fn mtu_text(mtu: Option<u32>) -> String {
    match mtu {
        Some(m) => format!("MTU {m}"),
        None => "MTU unknown".to_owned(),
    }
}

/// A receive call failed for a reason other than "nothing waiting" or bad input.
#[derive(Debug, thiserror::Error)]
#[error("receive failed: {0}")]
pub struct RecvError(#[from] pub io::Error);
