//! Small helpers of the transport tests (virtual, udp_multicast, kernel CAN): ID filters,
//! frames, and reading what arrived.

use std::time::{Duration, Instant};

use rollplant::can::transport::{Event, IdFilter, Received, Transport};
use rollplant::can::{CanId, Frame};

/// A filter of these standard IDs.
pub fn only(ids: &[u16]) -> IdFilter {
    let ids: Vec<CanId> = ids.iter().map(|&i| CanId::standard(i).unwrap()).collect();
    IdFilter::only(&ids)
}

/// A classic frame (panics on a bad ID or length).
pub fn frame(id: u32, data: &[u8]) -> Frame {
    Frame::new(id, data).unwrap()
}

/// Polls until `n` items arrived or `within` passed (a liveness bound, not a timing check).
pub fn recv_within(t: &mut dyn Transport, n: usize, within: Duration) -> Vec<Received> {
    let mut out = Vec::new();
    let deadline = Instant::now() + within;
    while out.len() < n && Instant::now() < deadline {
        match t.recv().unwrap() {
            Some(r) => out.push(r),
            None => std::thread::sleep(Duration::from_millis(1)),
        }
    }
    out
}

/// The frames of what arrived (panics on an error frame).
pub fn frames(rs: &[Received]) -> Vec<Frame> {
    rs.iter()
        .map(|r| match r.event {
            Event::Frame(f) => f,
            Event::Error(e) => panic!("unexpected error frame {e:?}"),
        })
        .collect()
}
