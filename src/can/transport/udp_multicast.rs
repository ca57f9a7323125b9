//! python-can's `udp_multicast` interface: CAN frames as msgpack datagrams on a multicast group.
//! Classic and CAN FD frames (up to 64 bytes), standard and extended IDs, as python-can's bus
//! sends them with its default `fd=True` (the datagram format is in `udp_wire.rs`).
//!
//! Sockets are set up as python-can sets up its own (bus.py): bound to the port on all addresses
//! with SO_REUSEADDR and SO_REUSEPORT (so python-can, `cantools monitor`, `can.logger` and
//! rollplant share it on one host), the group joined on the interface the routing table picks,
//! TTL / hop limit 1, kernel receive timestamps (SO_TIMESTAMPNS, converted to `CLOCK_MONOTONIC`
//! by [`ArrivalClock`]). The receive socket asks for a [`RECV_BUFFER_BYTES`] buffer
//! (SO_RCVBUFFORCE where allowed, else SO_RCVBUF, which the kernel caps at
//! `net.core.rmem_max`); [`UdpMulticast::recv_buffer_bytes`] and [`Counters::rx_buffer_bytes`]
//! say what it granted. SO_RXQ_OVFL is on: datagrams the kernel dropped on a full receive queue
//! are counted in [`Counters::rx_overflow_drops`].
//!
//! Own datagrams: multicast loops a datagram back to every local member, the sender included
//! (IP_MULTICAST_LOOP must stay on, or python-can on the same host would not hear us). We send
//! from a second socket, connected to the group, whose source address (local IP, ephemeral port)
//! no other socket on the host can have; a received datagram from exactly that address is ours
//! and is skipped. This beats remembering what we sent, which would also drop an identical frame
//! that someone else sent, and it beats filtering by ID, which breaks as soon as two endpoints
//! use the same IDs. python-can's own bus sends from its bound port, so it cannot tell its
//! datagrams apart and does not try.
//!
//! Where multicast works (Linux, measured on the build machines): the groups follow the routing
//! table, so on a normal host they go over the default interface (eth0 here, TTL 1: onto the
//! LAN). IPv4 multicast also works over `lo` once `224.0.0.0/4` is routed there; IPv6 multicast
//! over `lo` does not (the datagram is sent but never delivered, Udp6InDatagrams stays 0), so an
//! IPv6 group needs a multicast-capable interface (eth0, a veth). The tests run in a private
//! network namespace with IPv4 on `lo` and IPv6 on a veth pair (tests/common/netns.rs).

use std::io;
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr};
use std::os::fd::AsRawFd;
use std::time::SystemTime;

use nix::sys::socket::{MsgFlags, SockaddrStorage, recvmsg, setsockopt, sockopt};
use socket2::{Domain, Protocol, SockAddr, Socket, Type};

use super::recv_meta;
use super::udp_wire::{self, Decoded, MAX_DATAGRAM_OUT};
use super::{
    ArrivalClock, Counters, Event, IdFilter, Interface, OpenError, Received, RecvError, SendError,
    Transport,
};
use crate::can::Frame;

/// python-can's default port.
pub const DEFAULT_PORT: u16 = 43113;
/// python-can's default group (`UdpMulticastBus.DEFAULT_GROUP_IPv6`, site-local scope).
pub const DEFAULT_GROUP_V6: Ipv6Addr = Ipv6Addr::new(
    0xff15, 0x7079, 0x7468, 0x6f6e, 0x6465, 0x6d6f, 0x6d63, 0x6173,
);
/// python-can's IPv4 group (`UdpMulticastBus.DEFAULT_GROUP_IPv4`).
pub const DEFAULT_GROUP_V4: Ipv4Addr = Ipv4Addr::new(239, 74, 163, 2);

/// python-can reads up to 4096 bytes per datagram; so do we, and a longer one is malformed.
const MAX_DATAGRAM_IN: usize = 4096;
/// python-can's default hop limit / TTL: the datagrams stay on the local link.
const HOP_LIMIT: u32 = 1;
/// The receive buffer asked for: about 2 s of a 1 kHz command stream beside a junk flood of
/// thousands of datagrams per second (each datagram costs the buffer its whole skb, ~1-2 KiB
/// on loopback), so that a plant stall of a few hundred ms loses nothing.
pub const RECV_BUFFER_BYTES: usize = 8 << 20;

/// A python-can-compatible `udp_multicast` endpoint.
pub struct UdpMulticast {
    rx: Socket,
    tx: Socket,
    /// The source address of our own datagrams (the connected `tx` socket's local address).
    own: SocketAddr,
    group: SocketAddr,
    filter: IdFilter,
    counters: Counters,
    rx_buf: Box<[u8; MAX_DATAGRAM_IN]>,
    tx_buf: [u8; MAX_DATAGRAM_OUT],
    cmsg_buf: Vec<u8>,
    arrival: ArrivalClock,
    /// The kernel's cumulative drop count as last seen (SO_RXQ_OVFL).
    kernel_drops: u32,
}

impl std::fmt::Debug for UdpMulticast {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("UdpMulticast")
            .field("group", &self.group)
            .field("own", &self.own)
            .finish_non_exhaustive()
    }
}

impl UdpMulticast {
    /// Opens by python-can's channel: none for the default IPv6 group, else a group address,
    /// optionally with `:port` (`239.74.163.2`, `[ff15::1]:43114`).
    pub fn open_channel(channel: Option<&str>, filter: &IdFilter) -> Result<Self, OpenError> {
        let group = parse_channel(channel)?;
        Self::open(group, filter)
    }

    /// Joins `group` (a multicast address and port) and reads only the IDs in `filter`.
    pub fn open(group: SocketAddr, filter: &IdFilter) -> Result<Self, OpenError> {
        if !group.ip().is_multicast() {
            return Err(OpenError::BadChannel(group.to_string()));
        }
        let io_err = |source: io::Error| OpenError::Io {
            interface: Interface::UdpMulticast,
            channel: group.to_string(),
            source,
        };
        let rx = rx_socket(group).map_err(io_err)?;
        let granted = set_recv_buffer(&rx, RECV_BUFFER_BYTES).map_err(io_err)?;
        let tx = tx_socket(group).map_err(io_err)?;
        let own = tx
            .local_addr()
            .map_err(io_err)?
            .as_socket()
            .ok_or_else(|| io_err(io::ErrorKind::InvalidData.into()))?;
        Ok(Self {
            rx,
            tx,
            own,
            group,
            filter: filter.clone(),
            counters: Counters {
                rx_buffer_bytes: granted as u64,
                ..Counters::default()
            },
            rx_buf: Box::new([0; MAX_DATAGRAM_IN]),
            tx_buf: [0; MAX_DATAGRAM_OUT],
            cmsg_buf: nix::cmsg_space!(nix::sys::time::TimeSpec, u32),
            arrival: ArrivalClock::new(),
            kernel_drops: 0,
        })
    }

    /// Sets the receive buffer (asks for `bytes`; see the module doc) and returns what the
    /// kernel granted, in bytes as `SO_RCVBUF` reads back (the kernel doubles the request for
    /// its bookkeeping).
    pub fn set_recv_buffer(&mut self, bytes: usize) -> io::Result<usize> {
        let granted = set_recv_buffer(&self.rx, bytes)?;
        self.counters.rx_buffer_bytes = granted as u64;
        Ok(granted)
    }

    /// The receive buffer the kernel granted, bytes (as `SO_RCVBUF` reads back).
    pub fn recv_buffer_bytes(&self) -> usize {
        self.counters.rx_buffer_bytes as usize
    }

    /// The group and port this endpoint joined.
    pub fn group(&self) -> SocketAddr {
        self.group
    }

    /// The source address our datagrams carry (what other endpoints see as the sender).
    pub fn source_addr(&self) -> SocketAddr {
        self.own
    }

    /// One datagram, classified; `Ok(None)` when nothing is waiting.
    fn recv_one(&mut self) -> Result<Option<Step>, RecvError> {
        let fd = self.rx.as_raw_fd();
        let (len, truncated, source, timestamp) = {
            let mut iov = [io::IoSliceMut::new(&mut self.rx_buf[..])];
            let msg = match recvmsg::<SockaddrStorage>(
                fd,
                &mut iov,
                Some(&mut self.cmsg_buf),
                MsgFlags::MSG_DONTWAIT,
            ) {
                Ok(m) => m,
                Err(nix::errno::Errno::EAGAIN) => return Ok(None),
                Err(nix::errno::Errno::EINTR) => return Ok(Some(Step::Skip)),
                Err(e) => {
                    self.counters.io_errors += 1;
                    return Err(RecvError(io::Error::from(e)));
                }
            };
            let (timestamp, drops) = recv_meta::parse(&msg);
            recv_meta::count_drops(&mut self.counters, &mut self.kernel_drops, drops);
            (
                msg.bytes,
                msg.flags.contains(MsgFlags::MSG_TRUNC),
                msg.address.and_then(to_socket_addr),
                timestamp,
            )
        };
        if source == Some(self.own) {
            self.counters.own_echoes += 1;
            return Ok(Some(Step::Skip));
        }
        if truncated {
            self.counters.malformed += 1;
            return Ok(Some(Step::Skip));
        }
        let event = match udp_wire::decode(&self.rx_buf[..len]) {
            Ok(Decoded::Data(f)) if self.filter.contains(f.can_id()) => {
                self.counters.frames_in += 1;
                Event::Frame(f)
            }
            Ok(Decoded::Data(_)) | Ok(Decoded::Remote) => {
                self.counters.ignored += 1;
                return Ok(Some(Step::Skip));
            }
            Ok(Decoded::Error(e)) => {
                self.counters.count_error(&e);
                Event::Error(e)
            }
            Err(_) => {
                self.counters.malformed += 1;
                return Ok(Some(Step::Skip));
            }
        };
        let arrival_ns = self.arrival.arrival_ns(timestamp);
        Ok(Some(Step::Got(Received {
            event,
            timestamp,
            arrival_ns,
        })))
    }
}

enum Step {
    Got(Received),
    Skip,
}

fn to_socket_addr(a: SockaddrStorage) -> Option<SocketAddr> {
    if let Some(v4) = a.as_sockaddr_in() {
        return Some(SocketAddr::new(IpAddr::V4(v4.ip()), v4.port()));
    }
    a.as_sockaddr_in6()
        .map(|v6| SocketAddr::new(IpAddr::V6(v6.ip()), v6.port()))
}

/// The group and port a `udp_multicast` channel names.
fn parse_channel(channel: Option<&str>) -> Result<SocketAddr, OpenError> {
    let Some(ch) = channel else {
        return Ok(SocketAddr::new(IpAddr::V6(DEFAULT_GROUP_V6), DEFAULT_PORT));
    };
    let addr = ch
        .parse::<IpAddr>()
        .map(|ip| SocketAddr::new(ip, DEFAULT_PORT))
        .or_else(|_| ch.parse::<SocketAddr>())
        .map_err(|_| OpenError::BadChannel(ch.to_owned()))?;
    if !addr.ip().is_multicast() {
        return Err(OpenError::BadChannel(ch.to_owned()));
    }
    Ok(addr)
}

fn domain(group: SocketAddr) -> Domain {
    if group.is_ipv4() {
        Domain::IPV4
    } else {
        Domain::IPV6
    }
}

fn rx_socket(group: SocketAddr) -> io::Result<Socket> {
    let s = Socket::new(domain(group), Type::DGRAM, Some(Protocol::UDP))?;
    s.set_reuse_address(true)?;
    s.set_reuse_port(true)?;
    s.set_nonblocking(true)?;
    setsockopt(&s, sockopt::ReceiveTimestampns, &true)?;
    setsockopt(&s, sockopt::RxqOvfl, &1)?;
    match group.ip() {
        IpAddr::V4(g) => {
            s.bind(&SockAddr::from(SocketAddr::new(
                Ipv4Addr::UNSPECIFIED.into(),
                group.port(),
            )))?;
            s.join_multicast_v4(&g, &Ipv4Addr::UNSPECIFIED)?;
            // Linux otherwise also delivers other groups joined on this port by any socket.
            s.set_multicast_all_v4(false)?;
        }
        IpAddr::V6(g) => {
            // Without v6only a dual-stack socket would also get IPv4 traffic on the port.
            s.set_only_v6(true)?;
            s.bind(&SockAddr::from(SocketAddr::new(
                Ipv6Addr::UNSPECIFIED.into(),
                group.port(),
            )))?;
            s.join_multicast_v6(&g, 0)?;
            s.set_multicast_all_v6(false)?;
        }
    }
    Ok(s)
}

/// Asks for a receive buffer of `bytes` (SO_RCVBUFFORCE, which needs CAP_NET_ADMIN, else
/// SO_RCVBUF, capped by `net.core.rmem_max`); returns what SO_RCVBUF reads back.
fn set_recv_buffer(s: &Socket, bytes: usize) -> io::Result<usize> {
    if setsockopt(s, sockopt::RcvBufForce, &bytes).is_err() {
        setsockopt(s, sockopt::RcvBuf, &bytes)?;
    }
    Ok(nix::sys::socket::getsockopt(s, sockopt::RcvBuf)?)
}

fn tx_socket(group: SocketAddr) -> io::Result<Socket> {
    let s = Socket::new(domain(group), Type::DGRAM, Some(Protocol::UDP))?;
    match group {
        SocketAddr::V4(_) => {
            s.set_multicast_ttl_v4(HOP_LIMIT)?;
            s.set_multicast_loop_v4(true)?;
        }
        SocketAddr::V6(_) => {
            s.set_multicast_hops_v6(HOP_LIMIT)?;
            s.set_multicast_loop_v6(true)?;
        }
    }
    s.set_nonblocking(true)?;
    // connect() fixes the source address now, so `own` is what receivers will see.
    s.connect(&SockAddr::from(group))?;
    Ok(s)
}

impl Transport for UdpMulticast {
    fn recv_within(&mut self, junk_budget: &mut u32) -> Result<Option<Received>, RecvError> {
        while *junk_budget > 0 {
            match self.recv_one()? {
                None => return Ok(None),
                Some(Step::Got(r)) => return Ok(Some(r)),
                Some(Step::Skip) => *junk_budget -= 1,
            }
        }
        Ok(None)
    }

    fn send(&mut self, frame: &Frame) -> Result<(), SendError> {
        let n = udp_wire::encode(frame, SystemTime::now(), &mut self.tx_buf);
        let result = self.tx.send(&self.tx_buf[..n]);
        self.counters.count_send(result)
    }

    fn counters(&self) -> Counters {
        self.counters
    }

    fn interface(&self) -> Interface {
        Interface::UdpMulticast
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channel_names_python_can_groups() {
        assert_eq!(
            parse_channel(None).unwrap().to_string(),
            "[ff15:7079:7468:6f6e:6465:6d6f:6d63:6173]:43113"
        );
        assert_eq!(
            parse_channel(Some("239.74.163.2")).unwrap().to_string(),
            "239.74.163.2:43113"
        );
        assert_eq!(
            parse_channel(Some("[ff15::7]:5000")).unwrap().to_string(),
            "[ff15::7]:5000"
        );
        for bad in ["127.0.0.1", "vcan0", "::1", "239.74.163.2:x"] {
            let e = parse_channel(Some(bad)).unwrap_err().to_string();
            assert!(e.contains("is not a multicast group"), "{bad}: {e}");
        }
    }
}
