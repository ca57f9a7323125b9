//! The `udp_multicast` transport between endpoints of this process, on python-can's groups.
//! Each test runs in its own network namespace (see common/netns.rs).

mod common;

use std::net::UdpSocket;
use std::time::Duration;

use common::netns;
use common::transport::{frame, frames, only, recv_within};
use rollplant::can::transport::{
    ErrorKind, Event, IdFilter, Interface, Received, Transport, UdpMulticast, open,
};
use rollplant::can::{CanId, Frame};

/// Polls until `n` items arrived or 5 s passed (a liveness bound, not a timing check).
fn recv_n(t: &mut dyn Transport, n: usize) -> Vec<Received> {
    recv_within(t, n, Duration::from_secs(5))
}

/// Reads whatever is waiting after a short settle time.
fn drain(t: &mut dyn Transport) -> Vec<Received> {
    std::thread::sleep(Duration::from_millis(50));
    let mut out = Vec::new();
    while let Some(r) = t.recv().unwrap() {
        out.push(r);
    }
    out
}

fn three_endpoints(channel: Option<&str>) {
    let all = IdFilter::all();
    let mut a = open(Interface::UdpMulticast, channel, &all).unwrap();
    let mut b = open(Interface::UdpMulticast, channel, &all).unwrap();
    let mut c = open(Interface::UdpMulticast, channel, &all).unwrap();
    let sent = [
        frame(0x100, &[1, 2, 3]),
        frame(0x7FF, &[0xFF; 8]),
        frame(0, &[]),
    ];
    for f in &sent {
        a.send(f).unwrap();
    }
    let at_b = recv_n(b.as_mut(), 3);
    let at_c = recv_n(c.as_mut(), 3);
    assert_eq!(frames(&at_b), sent);
    assert_eq!(frames(&at_c), sent);
    assert!(
        at_b.iter().all(|r| r.timestamp.is_some()),
        "kernel timestamps"
    );
    // The sender hears its own datagrams and drops them.
    assert!(drain(a.as_mut()).is_empty());
    assert_eq!(a.counters().own_echoes, 3);
    assert_eq!(a.counters().frames_out, 3);
    assert_eq!(b.counters().frames_in, 3);
    assert_eq!(b.counters().own_echoes, 0);

    b.send(&frame(0x321, &[9])).unwrap();
    assert_eq!(frames(&recv_n(a.as_mut(), 1)), [frame(0x321, &[9])]);
    assert_eq!(frames(&recv_n(c.as_mut(), 1)), [frame(0x321, &[9])]);
    assert!(drain(b.as_mut()).is_empty());
    assert_eq!(b.counters().own_echoes, 1);
}

#[test]
fn default_ipv6_group_three_endpoints() {
    if netns::enter("default_ipv6_group_three_endpoints") {
        three_endpoints(None);
    }
}

#[test]
fn python_can_ipv4_group_three_endpoints() {
    if netns::enter("python_can_ipv4_group_three_endpoints") {
        three_endpoints(Some("239.74.163.2"));
    }
}

/// A python-can message as msgpack, built by hand with the keys python-can writes.
fn python_msg(id: u32, extended: bool, error: bool, data: &[u8]) -> Vec<u8> {
    use rmp::encode::*;
    let mut v = Vec::new();
    write_map_len(&mut v, 6).unwrap();
    write_str(&mut v, "arbitration_id").unwrap();
    write_uint(&mut v, u64::from(id)).unwrap();
    write_str(&mut v, "is_extended_id").unwrap();
    write_bool(&mut v, extended).unwrap();
    write_str(&mut v, "is_error_frame").unwrap();
    write_bool(&mut v, error).unwrap();
    write_str(&mut v, "channel").unwrap();
    write_str(&mut v, "can0").unwrap();
    write_str(&mut v, "dlc").unwrap();
    write_uint(&mut v, data.len() as u64).unwrap();
    write_str(&mut v, "data").unwrap();
    write_bin(&mut v, data).unwrap();
    v
}

#[test]
fn foreign_and_malformed_datagrams_are_counted_not_returned() {
    if !netns::enter("foreign_and_malformed_datagrams_are_counted_not_returned") {
        return;
    }
    let mut plant = UdpMulticast::open_channel(Some("239.74.163.2"), &only(&[0x100])).unwrap();
    let other = UdpSocket::bind("127.0.0.1:0").unwrap();
    let to = plant.group();
    let send = |bytes: &[u8]| {
        other.send_to(bytes, to).unwrap();
    };
    send(b"not msgpack at all");
    send(&python_msg(0x100, false, false, &[1, 2, 3])[..20]); // cut short
    send(&python_msg(0x200, false, false, &[5])); // not read by the plant
    send(&python_msg(0x100, true, false, &[5])); // extended ID 0x100, not the standard one read
    send(&python_msg(
        0x020 | 0x004,
        false,
        true,
        &[0, 0x10, 0, 0, 0, 0, 0, 0],
    ));
    send(&python_msg(0x100, false, false, &[7, 7]));
    let got = recv_n(&mut plant, 2);
    assert_eq!(got.len(), 2, "{got:?}");
    let Event::Error(e) = got[0].event else {
        panic!("{got:?}")
    };
    assert!(e.is(ErrorKind::NoAck) && e.is(ErrorKind::Controller));
    assert_eq!(e.data[1], 0x10);
    assert_eq!(got[1].event, Event::Frame(frame(0x100, &[7, 7])));
    let c = plant.counters();
    assert_eq!(
        (c.malformed, c.ignored, c.error_frames, c.frames_in),
        (2, 2, 1, 1)
    );
    assert_eq!(c.errors_of(ErrorKind::NoAck), 1);
    assert_eq!(c.errors_of(ErrorKind::Controller), 1);
    assert_eq!(c.errors_of(ErrorKind::BusOff), 0);
}

#[test]
fn junk_is_skipped_within_the_callers_budget_and_the_frame_behind_it_is_read() {
    if !netns::enter("junk_is_skipped_within_the_callers_budget_and_the_frame_behind_it_is_read") {
        return;
    }
    let mut plant = UdpMulticast::open_channel(Some("239.74.163.2"), &IdFilter::all()).unwrap();
    // The kernel turns receive timestamps on a few ms after the first socket asks for them
    // (a deferred static-key switch); until then a datagram is stamped when it is read.
    std::thread::sleep(Duration::from_millis(50));
    let other = UdpSocket::bind("127.0.0.1:0").unwrap();
    for _ in 0..200 {
        other.send_to(&[0xc1; 40], plant.group()).unwrap();
    }
    other
        .send_to(&python_msg(0x55, false, false, &[1]), plant.group())
        .unwrap();
    std::thread::sleep(Duration::from_millis(100));
    // A budget of 64: the call skips 64 bad datagrams, spends the budget and returns.
    let mut budget = 64;
    assert!(plant.recv_within(&mut budget).unwrap().is_none());
    assert_eq!(budget, 0, "budget spent: the queue was not empty");
    assert_eq!(plant.counters().malformed, 64);
    // A budget that covers the rest: the frame behind the junk in the same call.
    let mut budget = 1000;
    let got = plant.recv_within(&mut budget).unwrap().expect("the frame");
    assert_eq!(got.event, Event::Frame(frame(0x55, &[1])));
    assert_eq!(budget, 1000 - 136);
    assert_eq!(plant.counters().malformed, 200);
    // Kernel arrival times: on CLOCK_MONOTONIC, before the read and within the 100 ms sleep.
    let now = rollplant::can::transport::monotonic_ns();
    assert!(
        got.arrival_ns <= now && now - got.arrival_ns < 2_000_000_000,
        "{got:?} {now}"
    );
    assert!(
        now - got.arrival_ns >= 90_000_000,
        "arrived before the 100 ms sleep: {got:?} {now}"
    );
    let granted = plant.recv_buffer_bytes();
    println!("receive buffer granted: {granted} bytes");
    assert!(granted >= 1 << 20, "receive buffer {granted} bytes");
}

#[test]
fn a_full_receive_queue_is_counted_as_kernel_drops() {
    if !netns::enter("a_full_receive_queue_is_counted_as_kernel_drops") {
        return;
    }
    let mut plant = UdpMulticast::open_channel(Some("239.74.163.2"), &IdFilter::all()).unwrap();
    let granted = plant.set_recv_buffer(4096).unwrap();
    let other = UdpSocket::bind("127.0.0.1:0").unwrap();
    let sent = 2000u64;
    for i in 0..sent {
        other
            .send_to(
                &python_msg(0x55, false, false, &(i as u32).to_le_bytes()),
                plant.group(),
            )
            .unwrap();
    }
    std::thread::sleep(Duration::from_millis(50));
    let mut read = 0u64;
    while plant.recv().unwrap().is_some() {
        read += 1;
    }
    // The kernel's drop count rides on the datagrams queued after the drops: the next one
    // brings it.
    other
        .send_to(&python_msg(0x55, false, false, &[0xFF]), plant.group())
        .unwrap();
    std::thread::sleep(Duration::from_millis(20));
    while plant.recv().unwrap().is_some() {
        read += 1;
    }
    let sent = sent + 1;
    let c = plant.counters();
    println!(
        "receive buffer {granted} bytes: {read} of {sent} datagrams read, {} kernel drops",
        c.rx_overflow_drops
    );
    assert!(
        read < sent,
        "nothing dropped: the test did not overflow the queue"
    );
    assert!(read > 0);
    assert_eq!(
        read + c.rx_overflow_drops,
        sent,
        "every datagram read or counted"
    );
}

#[test]
fn extended_and_fd_frames_between_endpoints() {
    if !netns::enter("extended_and_fd_frames_between_endpoints") {
        return;
    }
    let ext = |raw| CanId::extended(raw).unwrap();
    let std_id = |raw| CanId::standard(raw).unwrap();
    for channel in [None, Some("239.74.163.2")] {
        let wanted = IdFilter::only(&[ext(0x1FFF_FFFF), ext(0x100), std_id(0x7FF)]);
        let mut plant = open(Interface::UdpMulticast, channel, &wanted).unwrap();
        let mut ecu = open(Interface::UdpMulticast, channel, &IdFilter::all()).unwrap();
        let fd64: Vec<u8> = (0..64u8).map(|i| i.wrapping_mul(37)).collect();
        let sent = [
            Frame::fd(ext(0x1FFF_FFFF), &fd64, true).unwrap(),
            Frame::classic(std_id(0x100), &[1]).unwrap(), // standard 0x100: not read
            Frame::classic(ext(0x100), &[2; 8]).unwrap(),
            Frame::fd(std_id(0x7FF), &[], false).unwrap(),
            Frame::fd(std_id(0x7FF), &[9; 48], false).unwrap(),
        ];
        for f in &sent {
            ecu.send(f).unwrap();
        }
        let got = frames(&recv_n(plant.as_mut(), 4));
        assert_eq!(got, [sent[0], sent[2], sent[3], sent[4]], "{channel:?}");
        assert!(drain(plant.as_mut()).is_empty());
        let c = plant.counters();
        assert_eq!(
            (c.frames_in, c.ignored, c.malformed),
            (4, 1, 0),
            "{channel:?}"
        );
    }
}
