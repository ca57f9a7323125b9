//! A second plant on the bus is noticed: a frame with one of the plant's own output IDs that the
//! plant did not send raises BusConflict in PLANT_HEALTH, is counted per output message and warned
//! about once per ID; a plant alone never raises it (the transports never return the plant's own
//! frames). Two plants on one virtual bus (lockstep, in process) and two `rollplant run` on one
//! udp_multicast group (in a private network namespace, see common/netns.rs), whose candump logs
//! hold the conflicting frames they read and replay bit for bit.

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

/// What a plant's own candump log says about a conflict, wall-clock ns: its first sent frame,
/// the tick that first read the other plant's frame (a conflicting frame is logged as read, at
/// the time of the tick that read it), and its PLANT_HEALTH frames with whether each carries
/// BusConflict.
struct ConflictLog {
    first_sent: u64,
    first_read: u64,
    health: Vec<(u64, bool)>,
}

fn conflict_log(bus: &Bus, log: &Path) -> ConflictLog {
    let records = read_log(std::io::BufReader::new(std::fs::File::open(log).unwrap())).unwrap();
    let sent =
        |r: &&rollplant::can::candump::CandumpLine| r.direction == Some(Direction::Transmitted);
    ConflictLog {
        first_sent: records
            .iter()
            .find(sent)
            .expect("the plant sent frames")
            .timestamp_ns,
        first_read: records
            .iter()
            .find(|r| r.direction == Some(Direction::Received))
            .expect("the plant read the other plant's frames")
            .timestamp_ns,
        health: records
            .iter()
            .filter(sent)
            .filter_map(|r| Some((r.timestamp_ns, health_conflict(bus, &r.frame)?)))
            .collect(),
    }
}

#[test]
fn two_rollplant_runs_on_one_udp_group_both_raise_bus_conflict_at_the_next_plant_health() {
    let test =
        "two_rollplant_runs_on_one_udp_group_both_raise_bus_conflict_at_the_next_plant_health";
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
    let mut longest_stall_ms = Vec::new();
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
        // A log that dropped records may lack the first frames this test reads.
        assert_eq!(s["log_dropped"], 0, "plant {who}'s log dropped records");
        let longest = s["stalls"]["longest"].as_array().unwrap().iter();
        longest_stall_ms.push(
            longest
                .map(|g| g["gap_ms"].as_f64().unwrap())
                .fold(0.0, f64::max),
        );
    }
    let (a_log, b_log) = (conflict_log(&bus, &log_a), conflict_log(&bus, &log_b));
    let ms = |ns: u64| ns as f64 * 1e-6;
    let b_start = b_log.first_sent;
    // The latency from B's first frame has three parts, each checked on its own: (1) A reads
    // B's first frame at its first tick after the frame arrived; (2) the first PLANT_HEALTH of
    // each plant from that tick on carries BusConflict; (3) PLANT_HEALTH goes out every 100 ms
    // (100 ticks). So each plant raises it within 100 ms of the tick that read the other's first
    // frame, and A's within 100 ms plus the delivery and the wait for A's next tick (which a
    // bound of 100 ms from B's first frame, as this test had, did not leave room for: A at
    // 100.093 ms, a CI run of 0e09688).
    //
    // (1): B sends its first frames after its first tick's step and A reads them at its next
    // wake-up: within 2 periods (the stall threshold) unless a plant stalled (a gap of more
    // than 2 periods between wake-ups), by at least the excess.
    let read_ms = ms(a_log.first_read.saturating_sub(b_start));
    assert!(
        a_log.first_read >= b_start,
        "A read a conflicting frame {:.3} ms before B's first frame",
        ms(b_start - a_log.first_read)
    );
    let stalled = longest_stall_ms.iter().copied().fold(0.0, f64::max);
    assert!(
        read_ms <= 2.0 || stalled >= read_ms - 1.0,
        "A read B's first frame {read_ms:.3} ms after B sent it, and neither plant stalled for \
         {:.3} ms (longest stalls A {:.3}, B {:.3} ms)",
        read_ms - 1.0,
        longest_stall_ms[0],
        longest_stall_ms[1]
    );
    let mut lat = Vec::new();
    for (log, who) in [(&a_log, "A"), (&b_log, "B")] {
        // (2): the first PLANT_HEALTH at or after the reading tick carries it, none before.
        let first_after = log.health.iter().find(|(t, _)| *t >= log.first_read);
        let &(raised, conflict) = first_after.expect("a PLANT_HEALTH after the conflict");
        assert!(
            conflict,
            "plant {who}'s first PLANT_HEALTH after the conflict lacks it"
        );
        let early = log
            .health
            .iter()
            .filter(|(t, c)| *c && *t < log.first_read)
            .count();
        assert_eq!(
            early, 0,
            "plant {who} raised BusConflict before reading a conflict"
        );
        // (3): within one PLANT_HEALTH period of the reading tick, plus the 2 periods a tick
        // may wake late without being a stall; a longer delay only with a measured stall.
        let health_ms = ms(raised - log.first_read);
        assert!(
            health_ms <= 102.0 || stalled >= health_ms - 100.0,
            "plant {who} raised BusConflict {health_ms:.3} ms after the tick that read the \
             conflict (longest stall {stalled:.3} ms)"
        );
        lat.push((ms(raised.saturating_sub(b_start)), health_ms));
    }
    // The logs hold the conflicting frames the plants read: a replay raises BusConflict at the
    // same ticks and reproduces every output.
    for log in [&log_a, &log_b] {
        let out = Command::new(env!("CARGO_BIN_EXE_rollplant"))
            .args(["replay", "--log"])
            .arg(log)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout) + String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "replay of {}: {text}", log.display());
        assert!(text.contains(" 0 differ"), "{text}");
    }
    println!(
        "BusConflict in PLANT_HEALTH after the second plant's first frame: A {:.1} ms (A read it \
         {read_ms:.3} ms after it was sent, then {:.1} ms to its next PLANT_HEALTH), B {:.1} ms \
         (A alone for {:.0} ms before)",
        lat[0].0,
        lat[0].1,
        lat[1].0,
        ms(b_start - a_log.first_sent)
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
