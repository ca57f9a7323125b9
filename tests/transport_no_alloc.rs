//! The receive and send paths allocate nothing once a transport is open (virtual and
//! udp_multicast here; socketcan in tests/kernel_can.rs).

#[path = "common/alloc_count.rs"]
mod alloc_count;
mod common;

#[global_allocator]
static ALLOC: alloc_count::Counting = alloc_count::Counting;

use alloc_count::allocations_in;
use common::netns;
use rollplant::can::transport::{IdFilter, Interface, Transport, open};
use rollplant::can::{CanId, Frame};

/// Round `i`'s classic frame with a standard ID.
fn classic(i: u32) -> Frame {
    Frame::new(i % 0x800, &i.to_le_bytes()).unwrap()
}

/// Round `i`'s frame of the four kinds in turn: classic and CAN FD (64 bytes, with and without
/// bit-rate switch), standard and extended IDs (even IDs in the filter below, odd ones not).
fn mixed(i: u32) -> Frame {
    let mut data = [0u8; 64];
    data[..4].copy_from_slice(&i.to_le_bytes());
    let std_id = CanId::standard((i % 0x800) as u16).unwrap();
    let ext = CanId::extended(0x1800_0000 + i).unwrap();
    match i % 4 {
        0 => Frame::classic(std_id, &data[..8]).unwrap(),
        1 => Frame::classic(ext, &data[..8]).unwrap(),
        2 => Frame::fd(ext, &data, true).unwrap(),
        _ => Frame::fd(std_id, &data, false).unwrap(),
    }
}

/// The even standard IDs and the even extended IDs `mixed` uses.
fn even_ids() -> IdFilter {
    let ids: Vec<CanId> = (0..0x800)
        .step_by(2)
        .filter_map(CanId::standard)
        .chain(
            (0..500)
                .step_by(2)
                .filter_map(|i| CanId::extended(0x1800_0000 + i)),
        )
        .collect();
    IdFilter::only(&ids)
}

/// 500 rounds of: a sends, b sends, both read everything waiting (own echoes and junk included).
fn exchange(a: &mut dyn Transport, b: &mut dyn Transport, frame: fn(u32) -> Frame) -> (u64, u64) {
    let mut got = 0u64;
    let allocs = allocations_in(|| {
        for i in 0..500u32 {
            let f = frame(i);
            a.send(&f).unwrap();
            b.send(&f).unwrap();
            for _ in 0..2 {
                while let Some(_r) = a.recv().unwrap() {
                    got += 1;
                }
                while let Some(_r) = b.recv().unwrap() {
                    got += 1;
                }
            }
        }
        // Whatever is still in flight.
        std::thread::sleep(std::time::Duration::from_millis(20));
        while let Some(_r) = a.recv().unwrap() {
            got += 1;
        }
        while let Some(_r) = b.recv().unwrap() {
            got += 1;
        }
    });
    (allocs, got)
}

#[test]
fn the_counter_sees_allocations() {
    let n = allocations_in(|| {
        std::hint::black_box(vec![1u8; 10]);
    });
    assert_eq!(n, 1);
}

#[test]
fn virtual_bus_paths_do_not_allocate() {
    let all = IdFilter::all();
    let mut a = open(Interface::Virtual, Some("noalloc"), &all).unwrap();
    let mut b = open(Interface::Virtual, Some("noalloc"), &all).unwrap();
    let (allocs, got) = exchange(a.as_mut(), b.as_mut(), classic);
    assert_eq!(got, 1000);
    assert_eq!(allocs, 0);
}

#[test]
fn udp_multicast_paths_do_not_allocate() {
    if !netns::enter("udp_multicast_paths_do_not_allocate") {
        return;
    }
    for channel in [None, Some("239.74.163.2")] {
        let even: Vec<CanId> = (0..0x800).step_by(2).filter_map(CanId::standard).collect();
        let filter = IdFilter::only(&even);
        let mut a = open(Interface::UdpMulticast, channel, &filter).unwrap();
        let mut b = open(Interface::UdpMulticast, channel, &filter).unwrap();
        let (allocs, got) = exchange(a.as_mut(), b.as_mut(), classic);
        // The odd IDs are outside the filter: those are read, counted and skipped.
        assert_eq!(got, 500, "{channel:?}");
        assert_eq!(a.counters().own_echoes, 500);
        assert_eq!(a.counters().ignored, 250);
        assert_eq!(allocs, 0, "{channel:?}");
    }
}

#[test]
fn fd_and_extended_frames_do_not_allocate() {
    let filter = even_ids();
    let mut a = open(Interface::Virtual, Some("noalloc-fd"), &filter).unwrap();
    let mut b = open(Interface::Virtual, Some("noalloc-fd"), &filter).unwrap();
    let (allocs, got) = exchange(a.as_mut(), b.as_mut(), mixed);
    // The virtual bus filters on the sender's side: the odd IDs never arrive.
    assert_eq!(got, 500);
    assert_eq!(allocs, 0);
    if !netns::enter("fd_and_extended_frames_do_not_allocate") {
        return;
    }
    for channel in [None, Some("239.74.163.2")] {
        let mut a = open(Interface::UdpMulticast, channel, &filter).unwrap();
        let mut b = open(Interface::UdpMulticast, channel, &filter).unwrap();
        let (allocs, got) = exchange(a.as_mut(), b.as_mut(), mixed);
        assert_eq!(got, 500, "{channel:?}");
        assert_eq!(a.counters().ignored, 250, "{channel:?}");
        assert_eq!(a.counters().malformed, 0, "{channel:?}");
        assert_eq!(allocs, 0, "{channel:?}");
    }
}

/// The receive path that reads the kernel's drop count (SO_RXQ_OVFL) and converts receive
/// timestamps: a receive queue too small for a burst, read with junk budgets.
#[test]
fn udp_drop_counting_and_junk_budget_paths_do_not_allocate() {
    if !netns::enter("udp_drop_counting_and_junk_budget_paths_do_not_allocate") {
        return;
    }
    let mut plant = rollplant::can::transport::UdpMulticast::open_channel(
        Some("239.74.163.2"),
        &IdFilter::all(),
    )
    .unwrap();
    plant.set_recv_buffer(4096).unwrap();
    let mut ecu = open(
        Interface::UdpMulticast,
        Some("239.74.163.2"),
        &IdFilter::all(),
    )
    .unwrap();
    let junk = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut got = 0u64;
    let allocs = allocations_in(|| {
        for round in 0..20u32 {
            for i in 0..100 {
                ecu.send(&classic(round * 100 + i)).unwrap();
                junk.send_to(&[0xc1; 40], plant.group()).unwrap();
            }
            std::thread::sleep(std::time::Duration::from_millis(2));
            loop {
                let mut budget = 16;
                match plant.recv_within(&mut budget).unwrap() {
                    Some(_) => got += 1,
                    None if budget == 0 => continue,
                    None => break,
                }
            }
        }
    });
    let c = plant.counters();
    println!(
        "{got} read, {} kernel drops, {} malformed",
        c.rx_overflow_drops, c.malformed
    );
    assert!(c.rx_overflow_drops > 0, "the queue did not overflow");
    assert!(got > 0);
    assert_eq!(allocs, 0);
}
