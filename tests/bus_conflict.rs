//! A second plant on the bus is noticed: a frame with one of the plant's own output IDs that the
//! plant did not send raises BusConflict in PLANT_HEALTH, is counted per output message and warned
//! about once per ID; a plant alone never raises it (the transports never return the plant's own
//! frames). Two plants on one virtual bus (lockstep, in process) and two `rollplant run` on one
//! udp_multicast group (in a private network namespace, see common/netns.rs).

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};

use common::bus::Bus;
use common::netns;
use rollplant::bus::FaultBits;
use rollplant::can::Frame;
use rollplant::can::candump::{Direction, read_log};
use rollplant::can::transport::{
    Counters, IdFilter, Interface, Received, RecvError, SendError, Transport, UdpMulticast,
    VirtualBus,
};
use rollplant::config::load_plant;
use rollplant::model::{Vehicle, VehicleParams};
use rollplant::plant::{LogRecord, Plant, PlantOnBus, faults_from_values, plant_filter};
use rollplant::rt::{LogSink, TickInfo};

/// A virtual endpoint that keeps what it sends, for reading the plant's own PLANT_HEALTH.
struct Tap {
    inner: VirtualBus,
    sent: Arc<Mutex<Vec<Frame>>>,
}

impl Transport for Tap {
    fn recv_within(&mut self, junk: &mut u32) -> Result<Option<Received>, RecvError> {
        self.inner.recv_within(junk)
    }
    fn send(&mut self, frame: &Frame) -> Result<(), SendError> {
        self.sent.lock().unwrap().push(*frame);
        self.inner.send(frame)
    }
    fn counters(&self) -> Counters {
        self.inner.counters()
    }
    fn interface(&self) -> Interface {
        Interface::Virtual
    }
}

fn plant_on(channel: &str, bus: &Bus) -> (PlantOnBus, Arc<Mutex<Vec<Frame>>>) {
    let plant = Plant::new(
        Vehicle::new(VehicleParams::paper()),
        Arc::clone(&bus.profile),
        load_plant(None).unwrap(),
    );
    let sent = Arc::new(Mutex::new(Vec::new()));
    let tap = Tap {
        inner: VirtualBus::open(Some(channel), &plant_filter(&bus.profile)),
        sent: Arc::clone(&sent),
    };
    // The ticks here run on a manual clock: frames are timed at the tick that reads them.
    (PlantOnBus::timed_at_read(plant, Box::new(tap)), sent)
}

/// Whether `f` is a PLANT_HEALTH frame with BusConflict set (None: not PLANT_HEALTH).
fn health_conflict(bus: &Bus, f: &Frame) -> Option<bool> {
    let (name, v) = bus.output(f)?;
    (name == "PLANT_HEALTH").then(|| faults_from_values(&v).contains(FaultBits::BUS_CONFLICT))
}

const MS: u64 = 1_000_000;

#[test]
fn two_plants_on_one_virtual_bus_both_raise_bus_conflict_within_100_ms() {
    let bus = Bus::new();
    let channel = "bus-conflict-two-plants";
    let (mut a, a_sent) = plant_on(channel, &bus);
    let mut b: Option<(PlantOnBus, Arc<Mutex<Vec<Frame>>>)> = None;
    let mut log = LogSink::<LogRecord>::none();
    const B_STARTS: u64 = 250;
    let (mut a_first, mut b_first) = (None, None);
    let mut a_health_before = 0;
    for tick in 0..600u64 {
        let now = tick * MS;
        if tick == B_STARTS {
            b = Some(plant_on(channel, &bus));
        }
        a.step(&TickInfo::on_time(now, MS), &mut log);
        if let Some((b, _)) = &mut b {
            b.step(&TickInfo::on_time(now, MS), &mut log);
        }
        for f in a_sent.lock().unwrap().drain(..) {
            match health_conflict(&bus, &f) {
                Some(true) if a_first.is_none() => a_first = Some(tick),
                Some(false) if tick < B_STARTS => a_health_before += 1,
                Some(true) if tick < B_STARTS => panic!("BusConflict with one plant alone"),
                _ => {}
            }
        }
        if let Some((_, sent)) = &b {
            for f in sent.lock().unwrap().drain(..) {
                if health_conflict(&bus, &f) == Some(true) && b_first.is_none() {
                    b_first = Some(tick);
                }
            }
        }
    }
    assert!(a_health_before >= 2, "plant A published PLANT_HEALTH alone");
    let (a_first, b_first) = (a_first.expect("A raised it"), b_first.expect("B raised it"));
    // B's first frames reach A in A's next tick, A's in B's first tick.
    let (a_lat, b_lat) = (a_first - B_STARTS, b_first - B_STARTS);
    println!("BusConflict in PLANT_HEALTH: plant A after {a_lat} ms, plant B after {b_lat} ms");
    assert!(a_lat <= 100 && b_lat <= 100, "A {a_lat} ms, B {b_lat} ms");
    let b = b.unwrap().0;
    for (h, who) in [(&a, "A"), (&b, "B")] {
        let conflicts = h.conflicts();
        let roll = conflicts.iter().find(|(n, _)| n == "ROLL_STATE").unwrap().1;
        assert!(roll > 300, "{who}: {conflicts:?}");
        assert!(
            h.plant
                .counters()
                .faults_seen
                .contains(FaultBits::BUS_CONFLICT)
        );
        assert_eq!(h.errors.recv, 0);
    }
}

#[test]
fn one_plant_alone_never_raises_bus_conflict() {
    let bus = Bus::new();
    let channel = "bus-conflict-alone";
    let (mut a, a_sent) = plant_on(channel, &bus);
    // An ECU and a listener on the same bus: neither sends a plant output.
    let mut ecu = VirtualBus::open(Some(channel), &IdFilter::all());
    let mut log = LogSink::<LogRecord>::none();
    let mut healths = 0;
    for tick in 0..1000u64 {
        ecu.send(&bus.steer(1.0, tick)).unwrap();
        a.step(&TickInfo::on_time(tick * MS, MS), &mut log);
        while let Ok(Some(_)) = ecu.recv() {}
        for f in a_sent.lock().unwrap().drain(..) {
            if let Some(c) = health_conflict(&bus, &f) {
                assert!(!c, "BusConflict at tick {tick}");
                healths += 1;
            }
        }
    }
    assert!(healths >= 9, "{healths} PLANT_HEALTH frames");
    assert!(a.conflicts().iter().all(|(_, n)| *n == 0));
    assert!(
        !a.plant
            .counters()
            .faults_seen
            .contains(FaultBits::BUS_CONFLICT)
    );
}

const GROUP: &str = "239.74.163.2";

fn start_run(candump: &Path, duration: &str) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .args(["run", "--interface", "udp_multicast", "--channel", GROUP])
        .args(["--speed-kmh", "75", "--json", "--duration", duration])
        .args(["--no-fifo", "--no-mlock", "--no-dma-latency"])
        .arg("--candump")
        .arg(candump)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start rollplant run")
}

/// Wall-clock times, ns, of the plant's first sent frame and of its first PLANT_HEALTH with
/// BusConflict, from its own candump log.
fn first_frame_and_conflict(bus: &Bus, log: &Path) -> (u64, Option<u64>) {
    let records = read_log(std::io::BufReader::new(std::fs::File::open(log).unwrap())).unwrap();
    let sent: Vec<_> = records
        .iter()
        .filter(|r| r.direction == Some(Direction::Transmitted))
        .collect();
    let first = sent.first().expect("the plant sent frames").timestamp_ns;
    let conflict = sent
        .iter()
        .find(|r| health_conflict(bus, &r.frame) == Some(true))
        .map(|r| r.timestamp_ns);
    (first, conflict)
}

#[test]
fn two_rollplant_runs_on_one_udp_group_both_raise_bus_conflict_within_100_ms() {
    let test = "two_rollplant_runs_on_one_udp_group_both_raise_bus_conflict_within_100_ms";
    if !netns::enter(test) {
        return;
    }
    let bus = Bus::new();
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("bus-conflict");
    std::fs::create_dir_all(&dir).unwrap();
    let (log_a, log_b) = (dir.join("a.log"), dir.join("b.log"));
    let a = start_run(&log_a, "3");
    std::thread::sleep(std::time::Duration::from_millis(1000));
    let b = start_run(&log_b, "1.5");
    let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
    let mut dropped = Vec::new();
    for (out, who) in [(&a, "A"), (&b, "B")] {
        let stderr = String::from_utf8_lossy(&out.stderr);
        eprintln!("plant {who} stderr:\n{stderr}");
        assert!(out.status.success(), "plant {who}: {}", out.status);
        let warning = "warning: another node sends 0x200 ROLL_STATE, one of this plant's outputs (a second plant?)";
        assert_eq!(stderr.matches(warning).count(), 1, "once per ID: {stderr}");
        assert_eq!(
            stderr
                .matches("another node sends 0x206 PLANT_HEALTH")
                .count(),
            1
        );
        let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert!(
            s["faults_seen"].as_str().unwrap().contains("BusConflict"),
            "{s}"
        );
        let roll = s["bus_conflicts"]
            .as_array()
            .unwrap()
            .iter()
            .find(|kv| kv[0] == "ROLL_STATE")
            .unwrap()[1]
            .as_u64()
            .unwrap();
        assert!(
            roll > 500,
            "plant {who} counted {roll} conflicting ROLL_STATE"
        );
        println!(
            "plant {who}: log records dropped {}, max model lag {} s, stalls {}",
            s["log_dropped"], s["max_model_lag_s"], s["stalls"]
        );
        dropped.push(s["log_dropped"].as_u64().unwrap());
    }
    let (a_start, a_conflict) = first_frame_and_conflict(&bus, &log_a);
    let (b_start, b_conflict) = first_frame_and_conflict(&bus, &log_b);
    let (a_conflict, b_conflict) = (a_conflict.expect("A raised it"), b_conflict.expect("B"));
    // B's first frame is its log's first: only a log that dropped records (printed above) may
    // lack B's true first frames.
    assert!(
        a_conflict > b_start || dropped[1] > 0,
        "A raised BusConflict {:.3} ms before B's first logged frame, and B's log dropped nothing",
        (b_start - a_conflict) as f64 * 1e-6
    );
    let ms = |ns: u64| ns as f64 * 1e-6;
    let (a_lat, b_lat) = (ms(a_conflict - b_start), ms(b_conflict - b_start));
    println!(
        "BusConflict in PLANT_HEALTH after the second plant's first frame: A {a_lat:.1} ms, B {b_lat:.1} ms (A alone for {:.0} ms before)",
        ms(b_start - a_start)
    );
    assert!(
        a_lat <= 100.0 && b_lat <= 100.0,
        "A {a_lat} ms, B {b_lat} ms"
    );
}

#[test]
fn one_rollplant_run_alone_on_a_udp_group_never_raises_bus_conflict() {
    let test = "one_rollplant_run_alone_on_a_udp_group_never_raises_bus_conflict";
    if !netns::enter(test) {
        return;
    }
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("bus-conflict");
    std::fs::create_dir_all(&dir).unwrap();
    let out = start_run(&dir.join("alone.log"), "1")
        .wait_with_output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(!stderr.contains("another node sends"), "{stderr}");
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(
        !s["faults_seen"].as_str().unwrap().contains("BusConflict"),
        "{s}"
    );
    let total: u64 = s["bus_conflicts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|kv| kv[1].as_u64().unwrap())
        .sum();
    assert_eq!(total, 0, "{s}");
    assert!(s["transport"]["own_echoes"].as_u64().unwrap() > 500, "{s}");
}

/// A frame of an identifier the plant neither reads nor sends is skipped by the transport and
/// raises UnknownId, and a plant that sees none does not raise it. Over udp_multicast, whose
/// filter runs in the plant's process (socketcan's kernel filter and the virtual bus drop such
/// frames before the plant could see them).
#[test]
fn frames_of_unknown_ids_raise_unknown_id() {
    if !netns::enter("frames_of_unknown_ids_raise_unknown_id") {
        return;
    }
    let bus = Bus::new();
    let group = Some("239.74.163.2");
    let plant = Plant::new(
        Vehicle::new(VehicleParams::paper()),
        Arc::clone(&bus.profile),
        load_plant(None).unwrap(),
    );
    let udp = UdpMulticast::open_channel(group, &plant_filter(&bus.profile)).unwrap();
    let mut a = PlantOnBus::timed_at_read(plant, Box::new(udp));
    let mut other = UdpMulticast::open_channel(group, &IdFilter::all()).unwrap();
    let mut log = LogSink::<LogRecord>::none();
    let mut faults = |a: &mut PlantOnBus, from: u64| {
        (from..from + 100).fold(FaultBits::NONE, |f, tick| {
            std::thread::sleep(std::time::Duration::from_micros(100));
            f | a.step(&TickInfo::on_time(tick * MS, MS), &mut log).faults
        })
    };
    assert!(!faults(&mut a, 0).contains(FaultBits::UNKNOWN_ID));
    other.send(&Frame::new(0x7AB, &[1, 2, 3]).unwrap()).unwrap();
    assert!(faults(&mut a, 100).contains(FaultBits::UNKNOWN_ID));
    assert_eq!(a.bus.counters().ignored, 1);
}
