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

/// 500 rounds of: a sends, b sends, both read everything waiting (own echoes and junk included).
fn exchange(a: &mut dyn Transport, b: &mut dyn Transport) -> (u64, u64) {
    let mut got = 0u64;
    let allocs = allocations_in(|| {
        for i in 0..500u32 {
            let f = Frame::new(i % 0x800, &i.to_le_bytes()).unwrap();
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
    let (allocs, got) = exchange(a.as_mut(), b.as_mut());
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
        let (allocs, got) = exchange(a.as_mut(), b.as_mut());
        // The odd IDs are outside the filter: those are read, counted and skipped.
        assert_eq!(got, 500, "{channel:?}");
        assert_eq!(a.counters().own_echoes, 500);
        assert_eq!(a.counters().ignored, 250);
        assert_eq!(allocs, 0, "{channel:?}");
    }
}
