//! Transports: how frames reach the plant and leave it.
//!
//! One small, object-safe interface ([`Transport`]) with three implementations named as python-can
//! names them: `socketcan` (the kernel's SocketCAN), `udp_multicast` (python-can's wire format, for
//! machines without kernel CAN) and `virtual` (in-process). The loop polls [`Transport::recv`]
//! until it returns `Ok(None)` and calls [`Transport::send`] for each frame it publishes; neither
//! blocks, and neither allocates after [`open`].
//!
//! Every received item carries its arrival time on `CLOCK_MONOTONIC` ([`Received::arrival_ns`],
//! the clock of the real-time loop): the kernel's receive timestamp converted once
//! ([`ArrivalClock`]) on `socketcan` and `udp_multicast`, the send time on the virtual bus.
//!
//! Junk (malformed input, IDs outside the filter, remote frames, our own datagrams) is skipped
//! and counted inside `recv`, against a budget the caller passes ([`Transport::recv_within`]):
//! the plant's loop gives each tick a junk budget of its own beside its frame budget, so junk
//! never ends a tick's reading early while commands are still waiting behind it.

mod arrival;
mod counters;
mod error;
mod filter;
mod reconnect;
mod recv_meta;
mod socketcan;
mod udp_multicast;
mod udp_wire;
mod virtual_bus;

use std::fmt;
use std::str::FromStr;
use std::time::SystemTime;

use crate::can::Frame;

pub use self::arrival::{ArrivalClock, monotonic_ns};
pub use self::counters::{BusError, Counters, ErrorKind};
pub use self::error::{NoCanReason, OpenError, RecvError, SendError};
pub use self::filter::IdFilter;
pub use self::reconnect::{
    Opener, OutageSpan, Outages, RETRY as REOPEN_PERIOD, Reconnecting, SPANS_KEPT, is_lost,
    open_reconnecting,
};
pub use self::socketcan::SocketCan;
pub use self::udp_multicast::{DEFAULT_GROUP_V4, DEFAULT_GROUP_V6, DEFAULT_PORT, UdpMulticast};
pub use self::virtual_bus::{DEFAULT_QUEUE_LEN, VirtualBus};

/// The transports, by python-can's interface names.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Interface {
    /// The kernel's SocketCAN (`can0`, `vcan0`, ...).
    Socketcan,
    /// python-can's `udp_multicast` wire format: one msgpack datagram per frame.
    UdpMulticast,
    /// An in-process bus: endpoints on the same channel name hear each other.
    #[default]
    Virtual,
}

impl Interface {
    /// All interfaces, in the order the CLI lists them.
    pub const ALL: [Interface; 3] = [
        Interface::Socketcan,
        Interface::UdpMulticast,
        Interface::Virtual,
    ];

    /// python-can's name for the interface.
    pub fn name(self) -> &'static str {
        match self {
            Interface::Socketcan => "socketcan",
            Interface::UdpMulticast => "udp_multicast",
            Interface::Virtual => "virtual",
        }
    }
}

impl fmt::Display for Interface {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Interface {
    type Err = OpenError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Interface::ALL
            .into_iter()
            .find(|i| i.name() == s)
            .ok_or_else(|| OpenError::UnknownInterface(s.to_owned()))
    }
}

/// What arrived on the bus.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Event {
    /// A data frame (classic or CAN FD, standard or extended ID) that passed the ID filter.
    Frame(Frame),
    /// An error frame: the controller or the bus reported a problem.
    Error(BusError),
}

/// One received item with its receive time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Received {
    /// The frame or error notification.
    pub event: Event,
    /// When it was received (the kernel's socket timestamp, `CLOCK_REALTIME`), if known.
    pub timestamp: Option<SystemTime>,
    /// When it arrived, on `CLOCK_MONOTONIC` in ns (the real-time loop's clock): the kernel's
    /// timestamp converted by [`ArrivalClock`] (socketcan, udp_multicast), the send time (the
    /// virtual bus), or the time it was read when there is no timestamp.
    pub arrival_ns: u64,
}

/// A CAN bus endpoint the real-time loop can poll.
///
/// Contract for every implementation: no call blocks, and no call allocates after the transport
/// was opened. Every transport carries classic and CAN FD frames with standard or extended IDs.
/// Input that is not for the plant (other IDs, remote frames, our own datagrams) or that is
/// malformed is counted in [`Counters`] and skipped, never returned as an error.
pub trait Transport: Send {
    /// Returns the next received frame or error notification, or `Ok(None)` when nothing is
    /// waiting. Skips at most [`RECV_JUNK_BUDGET`] ignored or malformed inputs per call, so a
    /// flood of junk cannot hold the caller; the rest is read on the next call. A loop that must
    /// tell "nothing waiting" from "junk budget spent" uses [`Transport::recv_within`].
    fn recv(&mut self) -> Result<Option<Received>, RecvError> {
        let mut budget = RECV_JUNK_BUDGET;
        self.recv_within(&mut budget)
    }

    /// As [`Transport::recv`], skipping junk (input counted as ignored, malformed or an own echo)
    /// only while `junk_budget` lasts: each skipped input takes one from it, and when it reaches
    /// 0 the call returns `Ok(None)` with the rest still queued (the caller sees the budget at 0
    /// and knows the queue was not empty).
    fn recv_within(&mut self, junk_budget: &mut u32) -> Result<Option<Received>, RecvError>;

    /// Queues a frame for sending. A full queue drops the frame, counts it in
    /// [`Counters::queue_full_drops`] and returns [`SendError::QueueFull`] at once.
    fn send(&mut self, frame: &Frame) -> Result<(), SendError>;

    /// What went in and out so far.
    fn counters(&self) -> Counters;

    /// Frames lost so far before they could be read, on a full receive queue: the kernel's
    /// (`SO_RXQ_OVFL`, [`Counters::rx_overflow_drops`]) and the virtual bus's
    /// ([`Counters::rx_overruns`]). A kernel drop count comes with the item queued after the
    /// drops, so this grows as that item is returned by `recv`.
    fn rx_drops(&self) -> u64 {
        let c = self.counters();
        c.rx_overflow_drops.saturating_add(c.rx_overruns)
    }

    /// Which kind of transport this is.
    fn interface(&self) -> Interface;

    /// Whether the bus is lost right now (interface gone, down or bus-off; see [`Reconnecting`]).
    /// Plain endpoints are never lost: their errors are returned as they come.
    fn lost(&self) -> bool {
        false
    }

    /// The outages so far (none for a plain endpoint).
    fn outages(&self) -> Outages {
        Outages::default()
    }
}

/// Most ignored or malformed inputs one [`Transport::recv`] call skips before it returns.
pub const RECV_JUNK_BUDGET: u32 = 1024;

/// Opens a transport by python-can's interface name and channel.
///
/// - `socketcan`: the channel is the interface name (`can0`, `vcan0`); required.
/// - `udp_multicast`: the channel is a multicast group (`239.74.163.2`, an `ff00::/8` address,
///   optionally with `:port`); none means python-can's default IPv6 group, port 43113.
/// - `virtual`: the channel is a bus name; none means the default bus.
///
/// `filter` says which IDs the plant reads; the others are dropped (by the kernel for socketcan).
pub fn open(
    interface: Interface,
    channel: Option<&str>,
    filter: &IdFilter,
) -> Result<Box<dyn Transport>, OpenError> {
    Ok(match interface {
        Interface::Socketcan => {
            let channel = channel.ok_or(OpenError::ChannelRequired(interface))?;
            Box::new(SocketCan::open(channel, filter)?)
        }
        Interface::UdpMulticast => Box::new(UdpMulticast::open_channel(channel, filter)?),
        Interface::Virtual => Box::new(VirtualBus::open(channel, filter)),
    })
}

/// A bus to open: which transport, on which channel (python-can's `interface` and `channel`).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Endpoint {
    /// The transport.
    pub interface: Interface,
    /// SocketCAN interface (`vcan0`), multicast group (`239.74.163.2`) or virtual bus name; the
    /// transport's default when `None` (SocketCAN has none).
    pub channel: Option<String>,
}

impl Endpoint {
    /// Opens this bus.
    pub fn open(&self, filter: &IdFilter) -> Result<Box<dyn Transport>, OpenError> {
        open(self.interface, self.channel.as_deref(), filter)
    }

    /// Opens this bus, reopening it when its interface is lost ([`open_reconnecting`]).
    pub fn open_reconnecting(&self, filter: &IdFilter) -> Result<Box<dyn Transport>, OpenError> {
        open_reconnecting(self.interface, self.channel.as_deref(), filter)
    }

    /// This bus's name as the interface token of a candump log line (`vcan0`, `239.74.163.2`, a
    /// virtual bus's name): the channel, else the transport's default (python-can's IPv6 group
    /// for udp_multicast, `default` for the virtual bus), else the interface's name; whitespace
    /// becomes `_`, so that the line still splits into its three fields.
    pub fn log_name(&self) -> String {
        let name = match (&self.channel, self.interface) {
            (Some(c), _) if !c.trim().is_empty() => c.clone(),
            (_, Interface::UdpMulticast) => DEFAULT_GROUP_V6.to_string(),
            (_, Interface::Virtual) => virtual_bus::DEFAULT_CHANNEL.to_owned(),
            (_, Interface::Socketcan) => self.interface.to_string(),
        };
        name.chars()
            .map(|c| if c.is_whitespace() { '_' } else { c })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_python_can_names_and_rejects_others() {
        for i in Interface::ALL {
            assert_eq!(i.name().parse::<Interface>().unwrap(), i);
            assert_eq!(i.to_string(), i.name());
        }
        let err = "udp-multicast"
            .parse::<Interface>()
            .unwrap_err()
            .to_string();
        assert!(err.contains("socketcan, udp_multicast, virtual"), "{err}");
    }

    #[test]
    fn a_bus_is_named_in_a_log_by_its_channel_or_the_transport_default() {
        let name = |interface, channel: Option<&str>| {
            Endpoint {
                interface,
                channel: channel.map(str::to_owned),
            }
            .log_name()
        };
        assert_eq!(name(Interface::Socketcan, Some("vcan0")), "vcan0");
        assert_eq!(
            name(Interface::UdpMulticast, Some("239.74.163.2")),
            "239.74.163.2"
        );
        assert_eq!(
            name(Interface::UdpMulticast, None),
            "ff15:7079:7468:6f6e:6465:6d6f:6d63:6173"
        );
        assert_eq!(name(Interface::Virtual, None), "default");
        assert_eq!(name(Interface::Virtual, Some("my bus\t1")), "my_bus_1");
    }

    #[test]
    fn socketcan_needs_a_channel() {
        let err = open(Interface::Socketcan, None, &IdFilter::all())
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("--channel"), "{err}");
    }
}
