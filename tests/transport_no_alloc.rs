//! The receive and send paths allocate nothing once a transport is open (virtual and
//! udp_multicast here; socketcan in tests/kernel_can.rs).

mod common;

#[global_allocator]
static ALLOC: common::alloc_count::Counting = common::alloc_count::Counting;

use common::alloc_count::allocations_in;
use common::netns;
use rollplant::can::transport::{
    Counters, IdFilter, Interface, Opener, Received, Reconnecting, RecvError, SendError, Transport,
    open,
};
use rollplant::can::{CanId, Frame};
use rollplant::config::load_plant;
use rollplant::model::{Vehicle, VehicleParams};
use rollplant::plant::{LogRecord, Plant, PlantOnBus, plant_filter};
use rollplant::rt::{LogSink, TickInfo};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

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

/// A virtual endpoint whose interface can be pulled: once `gone` is set, recv fails with ENODEV
/// and send with ENXIO, as a SocketCAN socket does after `ip link del`.
struct Pullable {
    inner: Box<dyn Transport>,
    gone: Arc<AtomicBool>,
}

impl Transport for Pullable {
    fn recv_within(&mut self, junk: &mut u32) -> Result<Option<Received>, RecvError> {
        if self.gone.load(Ordering::Relaxed) {
            return Err(RecvError(std::io::Error::from_raw_os_error(libc::ENODEV)));
        }
        self.inner.recv_within(junk)
    }
    fn send(&mut self, frame: &Frame) -> Result<(), SendError> {
        if self.gone.load(Ordering::Relaxed) {
            return Err(SendError::Io(std::io::Error::from_raw_os_error(
                libc::ENXIO,
            )));
        }
        self.inner.send(frame)
    }
    fn counters(&self) -> Counters {
        self.inner.counters()
    }
    fn interface(&self) -> Interface {
        Interface::Virtual
    }
}

/// The plant on the reconnecting wrapper, ticked as the loop ticks it, with an ECU on the bus:
/// no allocation on this (the loop's) thread, neither while connected nor through an outage
/// (loss, ticks while lost, the new endpoint taken over). Opening the new endpoint and freeing
/// the dead one allocate on the wrapper's helper thread, which this counter does not see.
#[test]
fn the_plant_on_the_reconnecting_wrapper_does_not_allocate_through_an_outage() {
    let channel = "noalloc-reconnect";
    let bus = common::bus::Bus::new();
    let filter = plant_filter(&bus.profile);
    let gone = Arc::new(AtomicBool::new(false));
    let first = Box::new(Pullable {
        inner: open(Interface::Virtual, Some(channel), &filter).unwrap(),
        gone: Arc::clone(&gone),
    });
    let reopen_filter = filter.clone();
    let reopened = Arc::new(AtomicBool::new(false));
    let reopened_flag = Arc::clone(&reopened);
    let opener: Opener = Box::new(move || {
        reopened_flag.store(true, Ordering::Relaxed);
        Ok(Box::new(Pullable {
            inner: open(Interface::Virtual, Some(channel), &reopen_filter)?,
            gone: Arc::new(AtomicBool::new(false)),
        }) as Box<dyn Transport>)
    });
    let wrapper = Reconnecting::new(first, opener, Duration::from_millis(20)).unwrap();
    let plant = Plant::new(
        Vehicle::new(VehicleParams::paper()),
        Arc::clone(&bus.profile),
        load_plant(None).unwrap(),
    );
    let mut on_bus = PlantOnBus::new(plant, Box::new(wrapper));
    let mut ecu = open(Interface::Virtual, Some(channel), &IdFilter::all()).unwrap();
    let mut log = LogSink::<LogRecord>::none();
    let (mut lost_ticks, mut heard, mut heard_after) = (0u64, 0u64, 0u64);
    let mut back_at = None;
    let allocs = allocations_in(|| {
        for tick in 0..3_000u64 {
            if tick == 1_000 {
                gone.store(true, Ordering::Relaxed);
            }
            let _ = ecu.send(&bus.steer(1.0, tick));
            let now = tick * 1_000_000;
            on_bus.step(&TickInfo::on_time(now, 1_000_000), &mut log);
            if on_bus.bus.lost() {
                lost_ticks += 1;
            } else if tick > 1_000 && back_at.is_none() {
                back_at = Some(tick);
            }
            while let Some(_r) = ecu.recv().unwrap() {
                heard += 1;
                if back_at.is_some() {
                    heard_after += 1;
                }
            }
            // Real time, as the loop runs: the helper reopens after its retry period.
            std::thread::sleep(Duration::from_micros(200));
        }
    });
    let o = on_bus.bus.outages();
    println!("outage: {lost_ticks} ticks lost, back at tick {back_at:?}, {o:?}");
    assert!(reopened.load(Ordering::Relaxed), "the helper reopened");
    assert_eq!(o.count, 1, "{o:?}");
    assert!(!o.ongoing && lost_ticks > 0 && back_at.is_some(), "{o:?}");
    assert!(
        heard_after > 1_000,
        "publishing resumed: {heard_after} of {heard}"
    );
    assert!(
        on_bus
            .plant
            .counters()
            .faults_seen
            .contains(rollplant::bus::FaultBits::BUS_LOST)
    );
    assert_eq!(allocs, 0, "allocations on the loop thread");
}
