//! The in-process `virtual` bus: many endpoints on a named channel, bounded queues.

mod common;

use common::transport::{frame, only};
use rollplant::can::transport::{Event, IdFilter, Interface, Transport, VirtualBus, open};
use rollplant::can::{CanId, Frame};

fn drain(t: &mut dyn Transport) -> Vec<Frame> {
    let mut out = Vec::new();
    while let Some(r) = t.recv().unwrap() {
        match r.event {
            Event::Frame(f) => out.push(f),
            Event::Error(e) => panic!("unexpected error frame {e:?}"),
        }
        assert!(r.timestamp.is_some());
    }
    out
}

#[test]
fn each_endpoint_hears_the_others_not_itself() {
    let all = IdFilter::all();
    let mut a = open(Interface::Virtual, Some("vt-three"), &all).unwrap();
    let mut b = open(Interface::Virtual, Some("vt-three"), &all).unwrap();
    let mut c = open(Interface::Virtual, Some("vt-three"), &all).unwrap();
    let mut elsewhere = open(Interface::Virtual, Some("vt-other"), &all).unwrap();
    a.send(&frame(0x100, &[1])).unwrap();
    b.send(&frame(0x200, &[2, 2])).unwrap();
    assert_eq!(drain(a.as_mut()), vec![frame(0x200, &[2, 2])]);
    assert_eq!(drain(b.as_mut()), vec![frame(0x100, &[1])]);
    assert_eq!(
        drain(c.as_mut()),
        vec![frame(0x100, &[1]), frame(0x200, &[2, 2])]
    );
    assert!(drain(elsewhere.as_mut()).is_empty());
    assert_eq!(a.counters().frames_out, 1);
    assert_eq!(c.counters().frames_in, 2);
    assert_eq!(a.interface(), Interface::Virtual);
}

#[test]
fn filter_keeps_only_the_ids_read() {
    let mut plant = VirtualBus::open(Some("vt-filter"), &only(&[0x101, 0x102]));
    let mut ecu = VirtualBus::open(Some("vt-filter"), &IdFilter::all());
    for id in [0x100, 0x101, 0x102, 0x7FF] {
        ecu.send(&frame(id, &[id as u8])).unwrap();
    }
    assert_eq!(
        drain(&mut plant),
        vec![frame(0x101, &[0x01]), frame(0x102, &[0x02])]
    );
}

#[test]
fn full_queue_drops_and_counts_without_blocking_the_sender() {
    let mut slow = VirtualBus::with_queue_len(Some("vt-full"), &IdFilter::all(), 4);
    let mut fast = VirtualBus::open(Some("vt-full"), &IdFilter::all());
    for i in 0..10u8 {
        fast.send(&frame(0x10, &[i])).unwrap();
    }
    assert_eq!(fast.counters().frames_out, 10);
    assert_eq!(slow.counters().rx_overruns, 6);
    // The oldest frames stay; the ones that did not fit were dropped.
    let got = drain(&mut slow);
    assert_eq!(
        got.iter().map(|f| f.data()[0]).collect::<Vec<_>>(),
        [0, 1, 2, 3]
    );
    // Once drained, the queue takes frames again.
    fast.send(&frame(0x10, &[99])).unwrap();
    assert_eq!(drain(&mut slow), vec![frame(0x10, &[99])]);
    assert_eq!(slow.counters().rx_overruns, 6);
}

#[test]
fn a_closed_endpoint_leaves_the_bus() {
    let mut a = VirtualBus::open(Some("vt-close"), &IdFilter::all());
    {
        let _b = VirtualBus::open(Some("vt-close"), &IdFilter::all());
    }
    let mut c = VirtualBus::open(Some("vt-close"), &IdFilter::all());
    a.send(&frame(1, &[])).unwrap();
    assert_eq!(drain(&mut c), vec![frame(1, &[])]);
}

#[test]
fn endpoints_work_across_threads() {
    let mut plant = VirtualBus::open(Some("vt-threads"), &IdFilter::all());
    let sender = std::thread::spawn(|| {
        let mut ecu = VirtualBus::open(Some("vt-threads"), &IdFilter::all());
        for i in 0..500u16 {
            ecu.send(&frame(u32::from(i % 0x800), &i.to_le_bytes()))
                .unwrap();
        }
    });
    sender.join().unwrap();
    let got = drain(&mut plant);
    assert_eq!(got.len(), 500);
    assert_eq!(got[499].data(), 499u16.to_le_bytes());
}

#[test]
fn extended_and_fd_frames_travel_and_filter_by_can_id() {
    let ext = |raw| CanId::extended(raw).unwrap();
    let std_id = |raw| CanId::standard(raw).unwrap();
    let wanted = IdFilter::only(&[ext(0x18DA_F110), std_id(0x123)]);
    let mut plant = VirtualBus::open(Some("vt-fd"), &wanted);
    let mut ecu = VirtualBus::open(Some("vt-fd"), &IdFilter::all());
    let fd64: Vec<u8> = (0..64).collect();
    let sent = [
        Frame::fd(ext(0x18DA_F110), &fd64, true).unwrap(),
        // The same numbers with the other ID kind: not in the filter.
        Frame::classic(std_id(0x110), &[1]).unwrap(),
        Frame::classic(ext(0x123), &[2]).unwrap(),
        Frame::fd(std_id(0x123), &[3; 12], false).unwrap(),
        Frame::classic(ext(0x18DA_F110), &[4; 8]).unwrap(),
    ];
    for f in &sent {
        ecu.send(f).unwrap();
    }
    let got = drain(&mut plant);
    assert_eq!(got, [sent[0], sent[3], sent[4]]);
    assert_eq!(got[0].data(), fd64.as_slice());
    assert!(got[0].is_fd() && got[0].bitrate_switch() && got[0].is_extended());
    assert!(got[1].is_fd() && !got[1].bitrate_switch() && !got[1].is_extended());
}
