//! The `socketcan` transport on a real Linux kernel, checked with can-utils.
//!
//! Needs kernel CAN and a `vcan0` that is up: run `scripts/vm/kernel-can-tests.sh`, which runs
//! this binary inside a QEMU VM (or directly where vcan0 exists). Without kernel CAN each test
//! prints `NOT RUN ...` to stderr and passes, so the default `cargo test` says what it skipped;
//! with ROLLPLANT_REQUIRE_KERNEL_CAN=1 (set by the VM runner) a missing kernel CAN fails instead.
//! The tests share vcan0, so they take turns (one lock).

use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::{Mutex, MutexGuard, mpsc};
use std::time::{Duration, Instant};

use rollplant::can::candump::parse_line;
use rollplant::can::transport::{
    ErrorKind, Event, IdFilter, NoCanReason, OpenError, Received, SendError, SocketCan, Transport,
};
use rollplant::can::{CanId, Frame};

#[path = "common/transport.rs"]
#[allow(dead_code)]
mod transport;
use transport::{frame, frames, only, recv_within};

#[path = "common/alloc_count.rs"]
mod alloc_count;

#[global_allocator]
static ALLOC: alloc_count::Counting = alloc_count::Counting;

const VCAN: &str = "vcan0";

/// Why kernel CAN cannot be used here, if it cannot.
fn missing_kernel_can() -> Option<String> {
    // SAFETY: plain socket(2); closed right away.
    let fd = unsafe { libc::socket(libc::AF_CAN, libc::SOCK_RAW, libc::CAN_RAW) };
    if fd < 0 {
        let e = std::io::Error::last_os_error();
        return Some(format!(
            "no kernel CAN here (socket(AF_CAN) -> errno {})",
            e.raw_os_error().unwrap_or(0)
        ));
    }
    // SAFETY: fd is ours.
    unsafe { libc::close(fd) };
    let ty = std::fs::read_to_string(format!("/sys/class/net/{VCAN}/type")).unwrap_or_default();
    if ty.trim() != "280" {
        return Some(format!(
            "kernel CAN works but there is no {VCAN} (sudo ip link add dev {VCAN} type vcan && sudo ip link set {VCAN} up)"
        ));
    }
    None
}

/// The lock on vcan0 when kernel CAN is here; otherwise prints NOT RUN (or fails when required).
fn kernel_can(test: &str) -> Option<MutexGuard<'static, ()>> {
    static VCAN_LOCK: Mutex<()> = Mutex::new(());
    if let Some(why) = missing_kernel_can() {
        assert!(
            std::env::var("ROLLPLANT_REQUIRE_KERNEL_CAN").as_deref() != Ok("1"),
            "ROLLPLANT_REQUIRE_KERNEL_CAN=1 but {why}"
        );
        not_run(test, &why);
        return None;
    }
    Some(VCAN_LOCK.lock().unwrap_or_else(|p| p.into_inner()))
}

/// Written straight to stderr, past the test harness's capture, so the skip shows in a plain
/// `cargo test`.
fn not_run(test: &str, why: &str) {
    let _ = writeln!(
        std::io::stderr(),
        "NOT RUN kernel_can::{test}: {why}; run scripts/vm/kernel-can-tests.sh"
    );
}

fn in_vm() -> bool {
    std::env::var("ROLLPLANT_IN_VM").as_deref() == Ok("1")
}

fn run(cmd: &str, args: &[&str]) {
    let status = Command::new(cmd)
        .args(args)
        .status()
        .unwrap_or_else(|e| panic!("cannot run {cmd}: {e} (install can-utils / iproute2)"));
    assert!(status.success(), "{cmd} {args:?}: {status}");
}

/// Polls until `n` items arrived or 10 s passed (a liveness bound, not a timing check).
fn recv_n(t: &mut dyn Transport, n: usize) -> Vec<Received> {
    recv_within(t, n, Duration::from_secs(10))
}

/// Waits for a plant started with `start_plant` to publish its first ROLL_STATE on vcan0 and
/// says how long it took. Under emulation a plant's start-up takes a while: one loaded CI run
/// measured 13.05 s from the ECU's first frame to the plant's first (a 10 s wait failed it),
/// and the machine may be loaded further still; 60 s is a guard against a hang, not a bound.
fn wait_until_the_plant_publishes(what: &str) {
    let mut watch = SocketCan::open(VCAN, &only(&[0x200])).unwrap();
    let started = Instant::now();
    let mut first = Vec::new();
    while first.is_empty() && started.elapsed() < Duration::from_secs(60) {
        first = recv_n(&mut watch, 1);
    }
    assert_eq!(first.len(), 1, "{what}: the plant publishes within 60 s");
    println!(
        "{what}: the plant's first ROLL_STATE {:.2} s after the wait began",
        started.elapsed().as_secs_f64()
    );
}

/// Where candump logs go for the host-side `cantools decode` step.
fn log_dir() -> PathBuf {
    let dir = std::env::var_os("ROLLPLANT_CANDUMP_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("kernel-can"));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn reads_cansend_frames_through_the_kernel_id_filter() {
    let Some(_vcan) = kernel_can("reads_cansend_frames_through_the_kernel_id_filter") else {
        return;
    };
    let mut plant = SocketCan::open(VCAN, &only(&[0x100, 0x101])).unwrap();
    for f in [
        "100#0102030405060708",
        "555#AA",      // an ID the plant does not read
        "00000100#BB", // extended ID 0x100
        "101#R",       // remote frame
        "101#",
        "100#FF",
    ] {
        run("cansend", &[VCAN, f]);
    }
    let got = recv_n(&mut plant, 3);
    assert_eq!(
        frames(&got),
        [
            frame(0x100, &[1, 2, 3, 4, 5, 6, 7, 8]),
            frame(0x101, &[]),
            frame(0x100, &[0xFF])
        ]
    );
    assert!(
        got.iter().all(|r| r.timestamp.is_some()),
        "kernel timestamps"
    );
    std::thread::sleep(Duration::from_millis(50));
    assert!(plant.recv().unwrap().is_none());
    let c = plant.counters();
    // The kernel filter dropped 0x555, the extended and the remote frame: none reached us.
    assert_eq!((c.frames_in, c.ignored, c.malformed), (3, 0, 0));
}

#[test]
fn frames_carry_kernel_timestamps_converted_to_the_loops_clock() {
    let Some(_vcan) = kernel_can("frames_carry_kernel_timestamps_converted_to_the_loops_clock")
    else {
        return;
    };
    use rollplant::can::transport::monotonic_ns;
    let mut plant = SocketCan::open(VCAN, &only(&[0x100, 0x123])).unwrap();
    let mut ecu = SocketCan::open(VCAN, &only(&[0x7FF])).unwrap();
    // The kernel switches receive timestamps on a little after the first socket asks.
    std::thread::sleep(Duration::from_millis(50));
    // Our own sends, each between two readings of CLOCK_MONOTONIC: vcan delivers inside the
    // send call, so each arrival lies between them (give or take the offset's error, < 50 us).
    let mut windows = Vec::new();
    for i in 0..50u16 {
        let before = monotonic_ns();
        ecu.send(&frame(0x100, &i.to_le_bytes())).unwrap();
        windows.push((before, monotonic_ns()));
        std::thread::sleep(Duration::from_millis(1));
    }
    std::thread::sleep(Duration::from_millis(20));
    let got = recv_n(&mut plant, 50);
    assert_eq!(got.len(), 50);
    let slack = 50_000;
    let mut worst = 0u64;
    for (r, (before, after)) in got.iter().zip(&windows) {
        assert!(r.timestamp.is_some(), "kernel timestamp");
        assert!(
            r.arrival_ns + slack >= *before && r.arrival_ns <= after + slack,
            "arrival {} outside its send window [{before}, {after}]",
            r.arrival_ns
        );
        worst = worst.max(r.arrival_ns.abs_diff(*before));
    }
    assert!(got.windows(2).all(|w| w[0].arrival_ns < w[1].arrival_ns));
    // Read 20 ms after the last send: the arrival is the kernel's time, not the read's.
    let read_lag = monotonic_ns() - got.last().unwrap().arrival_ns;
    assert!(read_lag >= 15_000_000, "read lag {read_lag} ns");
    // A cangen burst (1 ms gaps): increasing arrivals within the run of cangen.
    let before = monotonic_ns();
    run(
        "cangen",
        &[VCAN, "-g", "1", "-n", "20", "-I", "123", "-L", "8"],
    );
    let after = monotonic_ns();
    let burst = recv_n(&mut plant, 20);
    assert_eq!(burst.len(), 20);
    assert!(burst.windows(2).all(|w| w[0].arrival_ns < w[1].arrival_ns));
    assert!(
        burst
            .iter()
            .all(|r| (before..=after).contains(&r.arrival_ns))
    );
    let span = burst[19].arrival_ns - burst[0].arrival_ns;
    assert!(span >= 19_000_000, "20 frames 1 ms apart span {span} ns");
    println!(
        "arrival minus the time before the send: worst {:.1} us; cangen burst span {:.1} ms",
        worst as f64 / 1e3,
        span as f64 / 1e6
    );
}

#[test]
fn an_overflowing_receive_queue_is_counted_as_rx_overflow_drops_without_allocating() {
    let Some(_vcan) = kernel_can(
        "an_overflowing_receive_queue_is_counted_as_rx_overflow_drops_without_allocating",
    ) else {
        return;
    };
    let mut plant = SocketCan::open(VCAN, &only(&[0x100])).unwrap();
    let granted = plant.set_recv_buffer(1024).unwrap();
    // A reference socket read all along in a thread: what the bus carried.
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let reference = {
        let mut r = SocketCan::open(VCAN, &only(&[0x100])).unwrap();
        let stop = std::sync::Arc::clone(&stop);
        std::thread::spawn(move || {
            let mut n = 0u64;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                while let Some(_f) = r.recv().unwrap() {
                    n += 1;
                }
            }
            while let Some(_f) = r.recv().unwrap() {
                n += 1;
            }
            (n, r.counters().rx_overflow_drops)
        })
    };
    // The plant's socket is not read while cangen sends 20000 frames back to back (-i: on
    // past a full TX queue, so fewer may go out; the reference counts what did).
    run(
        "cangen",
        &[VCAN, "-g", "0", "-n", "20000", "-I", "100", "-L", "8", "-i"],
    );
    let mut read = 0u64;
    let mut drain = |plant: &mut SocketCan| {
        alloc_count::allocations_in(|| {
            while let Some(_r) = plant.recv().unwrap() {
                read += 1;
            }
        })
    };
    let mut allocs = drain(&mut plant);
    // The drop count rides on the frames queued after the drops: one more, now that the queue
    // has room, brings it.
    run("cansend", &[VCAN, "100#FF"]);
    std::thread::sleep(Duration::from_millis(50));
    allocs += drain(&mut plant);
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let (ref_read, ref_drops) = reference.join().unwrap();
    // What the bus carried: the reference socket's reads plus its own counted drops (under
    // emulation its thread does not always keep up).
    let on_bus = ref_read + ref_drops;
    let c = plant.counters();
    println!(
        "receive buffer {granted} bytes: {on_bus} frames on the bus (reference socket: {ref_read} \
         read, {ref_drops} dropped), plant socket: {read} read, {} counted as kernel drops",
        c.rx_overflow_drops
    );
    assert_eq!(allocs, 0, "the recvmsg path allocated");
    assert!(
        (10_000..=20_001).contains(&on_bus),
        "{on_bus} frames on the bus: cangen's up to 20000 and the one cansend"
    );
    assert!(c.rx_overflow_drops > 0, "no drops counted");
    assert_eq!(
        read + c.rx_overflow_drops,
        on_bus,
        "every frame read or counted as dropped"
    );
    assert_eq!(c.rx_buffer_bytes, granted as u64);
}

#[test]
fn socketcan_paths_do_not_allocate() {
    let Some(_vcan) = kernel_can("socketcan_paths_do_not_allocate") else {
        return;
    };
    let mut plant = SocketCan::open(VCAN, &only(&[0x100])).unwrap();
    let mut ecu = SocketCan::open(VCAN, &only(&[0x200])).unwrap();
    let mut got = 0;
    let allocs = alloc_count::allocations_in(|| {
        for i in 0..500u16 {
            ecu.send(&frame(0x100, &i.to_le_bytes())).unwrap();
            plant.send(&frame(0x200, &i.to_le_bytes())).unwrap();
            while let Some(_r) = plant.recv().unwrap() {
                got += 1;
            }
            while let Some(_r) = ecu.recv().unwrap() {
                got += 1;
            }
        }
    });
    assert_eq!(got, 1000);
    assert_eq!(allocs, 0);
}

#[test]
fn socketcan_fd_and_extended_paths_do_not_allocate() {
    let Some(_vcan) = kernel_can("socketcan_fd_and_extended_paths_do_not_allocate") else {
        return;
    };
    let ext = |raw| CanId::extended(raw).unwrap();
    let std_id = |raw| CanId::standard(raw).unwrap();
    let mut plant = SocketCan::open(VCAN, &IdFilter::only(&[std_id(0x100), ext(0x100)])).unwrap();
    let mut ecu = SocketCan::open(VCAN, &IdFilter::only(&[ext(0x18DA_F110)])).unwrap();
    let mut data = [0u8; 64];
    let mut got = 0;
    let allocs = alloc_count::allocations_in(|| {
        for i in 0..500u16 {
            data[..2].copy_from_slice(&i.to_le_bytes());
            let to_plant = if i % 2 == 0 {
                Frame::fd(ext(0x100), &data, true).unwrap()
            } else {
                Frame::classic(std_id(0x100), &data[..8]).unwrap()
            };
            ecu.send(&to_plant).unwrap();
            plant
                .send(&Frame::fd(ext(0x18DA_F110), &data[..48], i % 3 == 0).unwrap())
                .unwrap();
            while let Some(_r) = plant.recv().unwrap() {
                got += 1;
            }
            while let Some(_r) = ecu.recv().unwrap() {
                got += 1;
            }
        }
    });
    assert_eq!(got, 1000);
    assert_eq!(allocs, 0);
}

#[test]
fn candump_sees_what_we_send() {
    let Some(_vcan) = kernel_can("candump_sees_what_we_send") else {
        return;
    };
    let mut plant = SocketCan::open(VCAN, &only(&[])).unwrap();
    let mut dump = Command::new("candump")
        .args(["-L", VCAN])
        .stdout(Stdio::piped())
        .spawn()
        .expect("candump (can-utils)");
    let (tx, lines) = mpsc::channel();
    let out = dump.stdout.take().unwrap();
    std::thread::spawn(move || {
        for l in BufReader::new(out).lines().map_while(Result::ok) {
            let _ = tx.send(l);
        }
    });
    // candump gives no ready signal: send a probe until it shows one.
    let probe = frame(0x7F0, &[0xAA]);
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut probes = 0;
    loop {
        assert!(Instant::now() < deadline, "candump never printed the probe");
        plant.send(&probe).unwrap();
        probes += 1;
        if let Ok(l) = lines.recv_timeout(Duration::from_millis(50))
            && l.ends_with("7F0#AA")
        {
            break;
        }
    }
    // What the plant publishes in its first 10 ms of paper-fig5 (all six output messages), so
    // that the host can check the dump with `cantools decode dbc/rollplant.dbc` afterwards.
    let sent: Vec<Frame> = {
        let vehicle = rollplant::model::Vehicle::new(rollplant::model::VehicleParams::paper());
        let rule = rollplant::maneuver::named("paper-fig5").unwrap();
        let settings = rollplant::sim::SimSettings {
            speed: 75.0 / 3.6,
            bar_mode: rollplant::model::BarMode::Passive,
            hold_speed: true,
            dt: 1e-3,
            duration: 0.01,
        };
        let (samples, _) = rollplant::sim::simulate(&vehicle, &rule, &settings).unwrap();
        let profile = rollplant::bus::BusProfile::embedded().unwrap();
        rollplant::plant::offline_frames(&vehicle, &profile, &samples, 1e-3)
            .into_iter()
            .map(|(_, f)| f)
            .collect()
    };
    for f in &sent {
        plant.send(f).unwrap();
    }
    let mut logged = Vec::new();
    while logged.len() < sent.len() {
        let l = lines
            .recv_timeout(Duration::from_secs(10))
            .expect("candump output");
        if !l.ends_with("7F0#AA") {
            logged.push(l);
        }
    }
    let _ = dump.kill();
    let _ = dump.wait();
    // (1700000000.000100) vcan0 200#000000000000000A
    for (l, f) in logged.iter().zip(&sent) {
        let parts: Vec<&str> = l.split_whitespace().collect();
        assert_eq!(parts.len(), 3, "{l}");
        assert!(parts[0].starts_with('(') && parts[0].ends_with(')'), "{l}");
        assert_eq!(parts[1], VCAN);
        assert_eq!(parts[2], f.to_string());
    }
    let path = log_dir().join("candump-vcan0.log");
    std::fs::write(&path, logged.join("\n") + "\n").unwrap();
    println!("candump log of {} frames: {}", logged.len(), path.display());
    assert_eq!(plant.counters().frames_out, (sent.len() + probes) as u64);
}

#[test]
fn error_frames_are_reported_and_counted_by_kind() {
    let Some(_vcan) = kernel_can("error_frames_are_reported_and_counted_by_kind") else {
        return;
    };
    let mut plant = SocketCan::open(VCAN, &only(&[0x100])).unwrap();
    // vcan has no controller that could report errors; a frame with CAN_ERR_FLAG (0x20000000)
    // sent by another socket reaches error-filter subscribers as a kernel error frame would.
    // Class: CAN_ERR_CRTL (0x004) | CAN_ERR_BUSOFF (0x040); data[1] = CAN_ERR_CRTL_RX_PASSIVE.
    run("cansend", &[VCAN, "20000044#0010000000000000"]);
    run("cansend", &[VCAN, "100#01"]);
    let got = recv_n(&mut plant, 2);
    assert_eq!(got.len(), 2, "{got:?}");
    let Event::Error(e) = got[0].event else {
        panic!("expected an error frame first: {got:?}")
    };
    assert_eq!(e.class, 0x44);
    assert_eq!(e.data[1], 0x10);
    assert!(e.is(ErrorKind::Controller) && e.is(ErrorKind::BusOff) && !e.is(ErrorKind::NoAck));
    assert_eq!(got[1].event, Event::Frame(frame(0x100, &[1])));
    let c = plant.counters();
    assert_eq!(c.error_frames, 1);
    assert_eq!(c.errors_of(ErrorKind::Controller), 1);
    assert_eq!(c.errors_of(ErrorKind::BusOff), 1);
    assert_eq!(c.errors_of(ErrorKind::Protocol), 0);
}

#[test]
fn missing_or_non_can_interface_is_a_clear_error() {
    let Some(_vcan) = kernel_can("missing_or_non_can_interface_is_a_clear_error") else {
        return;
    };
    for (name, reason, says) in [
        (
            "rpnocan0",
            NoCanReason::NoSuchInterface,
            "no CAN here: there is no CAN interface \"rpnocan0\" (ENODEV, errno 19)",
        ),
        (
            "lo",
            NoCanReason::NotCan,
            "no CAN here: interface \"lo\" exists but is not a CAN device (ENODEV, errno 19)",
        ),
    ] {
        let err = SocketCan::open(name, &IdFilter::all()).unwrap_err();
        let OpenError::NoCan {
            errno, reason: r, ..
        } = &err
        else {
            panic!("{name}: expected NoCan, got {err:?}");
        };
        assert_eq!((*errno, *r), (libc::ENODEV, reason), "{name}");
        let msg = err.to_string();
        println!("{name}: {msg}");
        assert!(msg.starts_with(says), "{msg}");
        assert!(msg.contains("ip link add dev vcan0 type vcan"), "{msg}");
    }
}

/// A vcan of our own, deleted on drop.
struct OwnVcan(&'static str);

impl Drop for OwnVcan {
    fn drop(&mut self) {
        if let Ok(i) = socketcan::CanInterface::open(self.0) {
            let _ = i.delete();
        }
    }
}

#[test]
fn full_tx_queue_counts_enobufs_and_does_not_stall() {
    let test = "full_tx_queue_counts_enobufs_and_does_not_stall";
    let Some(_vcan) = kernel_can(test) else {
        return;
    };
    // vcan and QEMU's SJA1000 both finish a transmission inside the send call, so their TX queue
    // never fills (measured: 5000 of 5000 sends accepted on each). A token-bucket qdisc gives the
    // vcan a slow "wire" (500 frames/s) behind a 10-frame queue, as a busy bus does to a real
    // controller; a full queue then drops with ENOBUFS through the same kernel path.
    const IF: &str = "rpslow0";
    let _ = socketcan::CanInterface::open(IF).map(|i| i.delete());
    let iface = match socketcan::CanInterface::create_vcan(IF, None) {
        Ok(i) => i,
        Err(e) => {
            assert!(!in_vm(), "cannot create {IF}: {e}");
            return not_run(test, &format!("cannot create a vcan ({e}; needs root)"));
        }
    };
    let _own = OwnVcan(IF);
    iface.bring_up().unwrap();
    run(
        "tc",
        &[
            "qdisc", "replace", "dev", IF, "root", "tbf", "rate", "64kbit", "burst", "32", "limit",
            "160",
        ],
    );
    let mut reader = SocketCan::open(IF, &IdFilter::all()).unwrap();
    let mut plant = SocketCan::open(IF, &only(&[])).unwrap();
    const N: u64 = 2000;
    let (mut sent, mut dropped) = (0u64, 0u64);
    for i in 0..N {
        match plant.send(&frame(0x300, &(i as u16).to_le_bytes())) {
            Ok(()) => sent += 1,
            Err(SendError::QueueFull) => dropped += 1,
            Err(e) => panic!("send {i}: {e}"),
        }
    }
    let c = plant.counters();
    println!("{N} sends into a 10-frame queue: {sent} accepted, {dropped} dropped with ENOBUFS");
    assert!(dropped > 0, "the flood never filled the queue");
    assert_eq!(c.queue_full_drops, dropped);
    assert_eq!(c.frames_out, sent);
    assert_eq!(sent + dropped, N);
    // Exactly the accepted frames reach the bus; the dropped ones do not.
    let got = recv_n(&mut reader, sent as usize);
    assert_eq!(got.len() as u64, sent);
    std::thread::sleep(Duration::from_millis(100));
    assert!(reader.recv().unwrap().is_none());
    // Once the queue drained, sending works again.
    plant.send(&frame(0x301, &[1])).unwrap();
    assert_eq!(frames(&recv_n(&mut reader, 1)), [frame(0x301, &[1])]);
}

#[test]
fn two_sja1000_controllers_on_an_emulated_bus() {
    let test = "two_sja1000_controllers_on_an_emulated_bus";
    let Some(_vcan) = kernel_can(test) else {
        return;
    };
    // Only in the VM: on a bench can0/can1 may be a real bus that must not be reconfigured.
    if !in_vm() {
        return not_run(
            test,
            "runs only in the VM (its can0/can1 are QEMU's Kvaser PCI)",
        );
    }
    for name in ["can0", "can1"] {
        let i = socketcan::CanInterface::open(name).unwrap();
        let _ = i.bring_down();
        i.set_bitrate(500_000, None).unwrap();
        i.bring_up().unwrap();
    }
    let mut plant = SocketCan::open("can0", &only(&[0x100])).unwrap();
    let mut ecu = SocketCan::open("can1", &only(&[0x200])).unwrap();
    // Ping-pong: each frame crosses the emulated bus before the next is sent. (A flood is not
    // tested here: under TCG the emulated controllers accept a burst of 2000 without ENOBUFS and
    // lose most of it on the receiving side, differently from run to run; the ENOBUFS path is
    // checked deterministically on a vcan with a slow qdisc above.)
    for i in 0..50u8 {
        ecu.send(&frame(0x100, &[i; 8])).unwrap();
        assert_eq!(frames(&recv_n(&mut plant, 1)), [frame(0x100, &[i; 8])]);
        plant.send(&frame(0x200, &[i])).unwrap();
        assert_eq!(frames(&recv_n(&mut ecu, 1)), [frame(0x200, &[i])]);
    }
    println!("can0 <-> can1 over QEMU's CAN bus: 50/50 ping-pong frames each way");
    // The SJA1000 is a classic controller (MTU 16): a CAN FD frame is a clear, counted send
    // error, and classic frames still go.
    assert_eq!(plant.mtu(), Some(16));
    let fd = Frame::fd(CanId::standard(0x200).unwrap(), &[1; 12], true).unwrap();
    let err = plant.send(&fd).unwrap_err();
    assert!(
        matches!(err, SendError::FdUnsupported { mtu: Some(16) }),
        "{err:?}"
    );
    println!("CAN FD frame on can0: {err}");
    assert_eq!(plant.counters().fd_unsupported, 1);
    ecu.send(&frame(0x100, &[0xEE])).unwrap();
    assert_eq!(frames(&recv_n(&mut plant, 1)), [frame(0x100, &[0xEE])]);
}

/// `candump -L` on an interface, read on a thread; started once a probe frame shows it listens.
struct Capture {
    child: std::process::Child,
    lines: mpsc::Receiver<String>,
}

const PROBE: &str = "7F0#AA";

impl Capture {
    fn start(iface: &str) -> Self {
        // A large receive buffer (candump -r; root in the guest may force it past rmem_max): under
        // emulation candump is not always scheduled in time, and a default-sized buffer loses
        // frames of a 1 kHz bus.
        let mut child = Command::new("candump")
            .args(["-L", "-r", "16777216", iface])
            .stdout(Stdio::piped())
            .spawn()
            .expect("candump (can-utils)");
        let (tx, lines) = mpsc::channel();
        let out = child.stdout.take().unwrap();
        std::thread::spawn(move || {
            for l in BufReader::new(out).lines().map_while(Result::ok) {
                let _ = tx.send(l);
            }
        });
        let mut probe = SocketCan::open(iface, &only(&[])).unwrap();
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            assert!(Instant::now() < deadline, "candump never printed the probe");
            probe.send(&frame(0x7F0, &[0xAA])).unwrap();
            if let Ok(l) = lines.recv_timeout(Duration::from_millis(100))
                && l.ends_with(PROBE)
            {
                break;
            }
        }
        Self { child, lines }
    }

    /// Stops candump; returns what it logged, probes left out.
    fn stop(mut self) -> Vec<String> {
        // Whatever is still in flight on vcan0 reaches candump first.
        std::thread::sleep(Duration::from_millis(200));
        let _ = self.child.kill();
        let _ = self.child.wait();
        self.lines
            .try_iter()
            .filter(|l| !l.ends_with(PROBE))
            .collect()
    }
}

/// Starts `rollplant run` on vcan0 (no real-time set-up: the emulated VM cannot keep time anyway).
/// Stops a test's sender threads (`stop`) when the test ends, and kills its plant (`pid`) when
/// it ends in a panic, so neither goes on sending on vcan0 into the tests after it.
struct Cleanup {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    pid: libc::pid_t,
}

impl Drop for Cleanup {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if std::thread::panicking() {
            // SAFETY: kill(2) on the pid of a child the test started (it has not been reaped
            // while the test was still running).
            unsafe { libc::kill(self.pid, libc::SIGKILL) };
        }
    }
}

fn start_plant(extra: &[&str]) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .args(["run", "--interface", "socketcan", "--channel", VCAN])
        .args(["--speed-kmh", "75", "--bar", "passive", "--json"])
        .args(["--no-fifo", "--no-mlock", "--no-dma-latency"])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start rollplant run")
}

/// Stops the plant as a user does (Ctrl-C) and returns its JSON summary.
fn stop_plant(plant: std::process::Child) -> serde_json::Value {
    // SAFETY: kill(2) on the pid of a child we started and have not reaped.
    unsafe { libc::kill(plant.id() as libc::pid_t, libc::SIGINT) };
    let out = plant.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "rollplant run: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("rollplant run --json")
}

/// Count of `name` in a `[[name, count], ...]` list of a summary.
fn count(list: &serde_json::Value, name: &str) -> u64 {
    list.as_array()
        .unwrap()
        .iter()
        .find(|kv| kv[0] == name)
        .and_then(|kv| kv[1].as_u64())
        .unwrap_or_else(|| panic!("{name} in {list}"))
}

fn rejected(summary: &serde_json::Value) -> u64 {
    summary["rejected"]
        .as_array()
        .unwrap()
        .iter()
        .map(|kv| kv[1].as_u64().unwrap())
        .sum()
}

/// Under emulation the ECU does not keep time either: it skips releases and sends its next
/// frame with the next counter after a pause. A pause of more than 15 periods with a counter
/// that steps by one is a CounterJump by arrival time (the 4-bit counter may have wrapped);
/// candump's kernel timestamps give the ECU's gaps as they arrived. Every jump must be one of
/// those pauses (give or take 0.1 ms at the 15 ms edge), and every pause must have a verdict: a
/// jump, or a resynchronisation (a held frame) when the message timed out first (beyond 50 ms
/// since its last *accepted* frame, which a run of jumps also reaches). Returns the plant's
/// CounterJumps.
fn jumps_are_the_ecus_pauses(plant: &serde_json::Value, bus: &[String]) -> u64 {
    let gaps = steer_gaps(bus);
    let jumps = count(&plant["rejected"], "counter jump");
    let sure = gaps
        .iter()
        .filter(|&&g| g > 15_100_000 && g < 49_000_000)
        .count() as u64;
    let maybe = gaps.iter().filter(|&&g| g > 14_900_000).count() as u64;
    let held = plant["synchronising"].as_u64().unwrap();
    println!(
        "STEER_CMD arrival gaps (candump): {sure} in (15.1, 49) ms, {maybe} over 14.9 ms; plant \
         CounterJumps {jumps}, held {held}, timeouts {}",
        plant["timeouts"]
    );
    assert!(
        jumps <= maybe,
        "{jumps} CounterJumps for {maybe} ECU pauses: {plant}"
    );
    assert!(
        jumps + held >= sure,
        "{sure} ECU pauses but {jumps} CounterJumps and {held} held frames: {plant}"
    );
    jumps
}

/// The arrival gaps between consecutive STEER_CMD (0x100) frames of a candump log, ns.
fn steer_gaps(lines: &[String]) -> Vec<u64> {
    let times: Vec<u64> = lines
        .iter()
        .filter_map(|l| parse_line(l).ok())
        .filter(|r| r.frame.id() == 0x100)
        .map(|r| r.timestamp_ns)
        .collect();
    times
        .windows(2)
        .map(|w| w[1].saturating_sub(w[0]))
        .collect()
}

/// Frames of a candump log by identifier (`(ts) vcan0 ID#DATA`, optionally ` R`/` T`).
fn ids(lines: &[String]) -> std::collections::BTreeMap<u16, u64> {
    let mut by_id = std::collections::BTreeMap::new();
    for l in lines {
        let frame = l.split_whitespace().nth(2).unwrap_or_else(|| panic!("{l}"));
        let id = u16::from_str_radix(frame.split('#').next().unwrap(), 16).unwrap();
        *by_id.entry(id).or_insert(0) += 1;
    }
    by_id
}

#[test]
fn plant_on_vcan0_against_rollplant_ecu_then_canplayer() {
    let test = "plant_on_vcan0_against_rollplant_ecu_then_canplayer";
    let Some(_vcan) = kernel_can(test) else {
        return;
    };
    let dir = log_dir();
    let profile = rollplant::bus::BusProfile::embedded().unwrap();

    // 1. `rollplant run` against `rollplant ecu`, candump watching the bus.
    let capture = Capture::start(VCAN);
    let plant = start_plant(&[]);
    let record = dir.join("ecu-record.log");
    let ecu = Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .args(["ecu", "--interface", "socketcan", "--channel", VCAN])
        .args([
            "--maneuver",
            "paper-fig5",
            "--speed-kmh",
            "75",
            "--duration",
            "1.5",
        ])
        .args(["--connect-timeout", "30", "--json"])
        .args(["--no-fifo", "--no-mlock", "--no-dma-latency"])
        .arg("--record")
        .arg(&record)
        .output()
        .expect("run rollplant ecu");
    let summary = stop_plant(plant);
    let bus = capture.stop();
    assert!(
        ecu.status.success(),
        "rollplant ecu: {}\n{}{}",
        ecu.status,
        String::from_utf8_lossy(&ecu.stdout),
        String::from_utf8_lossy(&ecu.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&ecu.stdout).unwrap();
    std::fs::write(dir.join("bench-vcan0.log"), bus.join("\n") + "\n").unwrap();
    let seen = ids(&bus);
    println!(
        "rollplant ecu on vcan0: {} of {} samples, max roll {} deg, plant ticks {} (overruns {}); \
         candump saw {} frames: {seen:?}",
        report["samples"],
        report["expected_samples"],
        report["summary"]["max_roll_deg"],
        summary["ticks"],
        summary["overruns"],
        bus.len()
    );
    assert_eq!(report["complete"], true);
    assert_eq!(report["bad_frames"], 0);
    let jumps = jumps_are_the_ecus_pauses(&summary, &bus);
    assert_eq!(rejected(&summary), jumps, "no other rejection: {summary}");
    let steer_sent = count(&report["frames_sent"], "STEER_CMD");
    // Every STEER_CMD sent was accepted, rejected as a jump after a pause, or held as the first
    // of a resynchronisation (at start and after a timeout: emulation stalls the plant now and
    // then).
    let held = summary["synchronising"].as_u64().unwrap();
    assert_eq!(
        count(&summary["frames_in"], "STEER_CMD")
            + held
            + jumps
            + summary["rx_drops"].as_u64().unwrap(),
        steer_sent
    );
    assert!(held >= 1, "the first frame is held");
    // candump saw every frame both sides sent.
    assert_eq!(seen.get(&0x100).copied(), Some(steer_sent));
    assert_eq!(
        seen.get(&0x102).copied(),
        Some(count(&report["frames_sent"], "PLANT_CTRL"))
    );
    assert_eq!(
        seen.get(&0x200).copied(),
        Some(count(&summary["frames_out"], "ROLL_STATE"))
    );
    assert_eq!(seen.len(), 9, "every message but ABAR_CMD (passive bar)");

    // 2. canplayer replays the steering the ECU recorded (its T lines) into a fresh plant.
    let recorded = std::fs::read_to_string(&record).unwrap();
    let steering: Vec<&str> = recorded
        .lines()
        .filter_map(|l| l.strip_suffix(" T"))
        .collect();
    let steering_log = dir.join("steering.log");
    std::fs::write(&steering_log, steering.join("\n") + "\n").unwrap();
    let steer_lines = steering.iter().filter(|l| l.contains(" 100#")).count() as u64;
    assert_eq!(steer_lines, steer_sent, "the record holds every STEER_CMD");
    let capture = Capture::start(VCAN);
    let plant_log = dir.join("plant-canplayer.log");
    let plant = start_plant(&["--candump", plant_log.to_str().unwrap()]);
    wait_until_the_plant_publishes("canplayer's plant");
    run("canplayer", &["-I", steering_log.to_str().unwrap()]);
    // The plant reads in real time, and under emulation it can be some ticks behind when
    // canplayer's last frame is on the bus: let it read the queue before it is stopped, or the
    // frames still queued would be missing from its counts.
    std::thread::sleep(Duration::from_millis(500));
    let summary = stop_plant(plant);
    let bus = capture.stop();
    std::fs::write(dir.join("canplayer-vcan0.log"), bus.join("\n") + "\n").unwrap();
    let played = ids(&bus);
    let plant_records = rollplant::can::candump::read_log(std::io::BufReader::new(
        std::fs::File::open(&plant_log).unwrap(),
    ))
    .unwrap();
    let max_roll = plant_records
        .iter()
        .filter_map(|r| profile.decode_output(&r.frame))
        .map(|(_, v)| v.get(rollplant::bus::quantity::Output::RollAngle).abs())
        .filter(|r| !r.is_nan())
        .fold(0.0, f64::max);
    println!(
        "canplayer replayed {} frames ({steer_lines} STEER_CMD) into rollplant run: accepted {}, \
         rejected {}, max roll {max_roll:.3} deg; candump saw {played:?}",
        steering.len(),
        summary["frames_in"],
        rejected(&summary)
    );
    assert_eq!(played.get(&0x100).copied(), Some(steer_lines));
    // canplayer keeps the recorded gaps, but under emulation it falls behind and then sends what
    // is due in a burst: beyond the flood limit the plant drops frames, and the frame after a
    // dropped one is rejected once for its counter jump. Every frame is accounted for (the first,
    // and the first after a timeout, held until the next proves the counter alive), and no other
    // rejection is allowed.
    println!("rejected by kind: {}", summary["rejected"]);
    let accepted = count(&summary["frames_in"], "STEER_CMD");
    let burst = count(&summary["rejected"], "flood") + count(&summary["rejected"], "counter jump");
    let held = summary["synchronising"].as_u64().unwrap();
    // Frames the kernel dropped on the plant's full receive queue are counted as its drops.
    let drops = summary["rx_drops"].as_u64().unwrap();
    println!(
        "kernel drops {drops} (receive buffer {} bytes)",
        summary["transport"]["rx_buffer_bytes"]
    );
    assert_eq!(accepted + rejected(&summary) + held + drops, steer_lines);
    assert_eq!(rejected(&summary), burst, "{summary}");
    // canplayer also keeps the recorded ECU's pauses (it skipped releases under emulation):
    // each pause of more than 15 periods is a CounterJump by arrival time, as in part 1. Every
    // jump is one of those pauses or follows a flood drop.
    let jumps = count(&summary["rejected"], "counter jump");
    let floods = count(&summary["rejected"], "flood");
    let pauses = steer_gaps(&bus).iter().filter(|&&g| g > 14_900_000).count() as u64;
    println!(
        "replayed STEER_CMD pauses over 14.9 ms: {pauses}; CounterJumps {jumps}, floods {floods}"
    );
    assert!(
        jumps <= pauses + floods,
        "{jumps} jumps, {pauses} pauses, {floods} floods"
    );
    assert!(
        (accepted + jumps) * 10 > steer_lines * 9,
        "most of the steering was applied (or rejected only after the recorded pauses)"
    );
    assert!(
        max_roll > 1.0,
        "the replayed steering turned the car: {max_roll} deg"
    );
}

fn hex(data: &[u8]) -> String {
    data.iter().map(|b| format!("{b:02X}")).collect()
}

fn interface_mtu(iface: &str) -> u32 {
    std::fs::read_to_string(format!("/sys/class/net/{iface}/mtu"))
        .unwrap()
        .trim()
        .parse()
        .unwrap()
}

#[test]
fn extended_and_fd_frames_with_cansend_and_candump() {
    let test = "extended_and_fd_frames_with_cansend_and_candump";
    let Some(_vcan) = kernel_can(test) else {
        return;
    };
    if interface_mtu(VCAN) != 72 {
        assert!(!in_vm(), "the VM's vcan0 is made with MTU 72");
        return not_run(
            test,
            &format!("{VCAN} has the classic MTU (sudo ip link set {VCAN} down mtu 72 up)"),
        );
    }
    let ext = |raw| CanId::extended(raw).unwrap();
    let std_id = |raw| CanId::standard(raw).unwrap();
    let mut plant = SocketCan::open(
        VCAN,
        &IdFilter::only(&[ext(0x18DA_F110), std_id(0x123), ext(0x1FFF_FFFF)]),
    )
    .unwrap();
    assert_eq!(plant.mtu(), Some(72));

    // 1. cansend -> our transport, through the kernel filters for both ID kinds.
    let fd64: Vec<u8> = (0..64u8).map(|i| i.wrapping_mul(13) ^ 0x3C).collect();
    let fd12: Vec<u8> = (0..12u8).collect();
    for f in [
        "18DAF110#0102030405060708".to_owned(),
        "00000123#AA".to_owned(), // extended 0x123: not the standard 0x123 read
        "110#01".to_owned(),      // standard 0x110: not the extended 0x18DAF110 read
        "18DAF110#R".to_owned(),  // remote frame
        format!("123##1{}", hex(&fd64)),
        format!("1FFFFFFF##0{}", hex(&fd12)),
        "123##0".to_owned(),
    ] {
        run("cansend", &[VCAN, &f]);
    }
    let got = frames(&recv_n(&mut plant, 4));
    assert_eq!(
        got,
        [
            Frame::classic(ext(0x18DA_F110), &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap(),
            Frame::fd(std_id(0x123), &fd64, true).unwrap(),
            Frame::fd(ext(0x1FFF_FFFF), &fd12, false).unwrap(),
            Frame::fd(std_id(0x123), &[], false).unwrap(),
        ]
    );
    std::thread::sleep(Duration::from_millis(50));
    assert!(plant.recv().unwrap().is_none());
    let c = plant.counters();
    // The kernel filters dropped the other ID kinds and the remote frame: none reached us.
    assert_eq!((c.frames_in, c.ignored, c.malformed), (4, 0, 0));

    // 2. our transport -> candump.
    let capture = Capture::start(VCAN);
    let sent = [
        Frame::classic(ext(0x0CF0_0400), &[0xDE, 0xAD, 0xBE, 0xEF]).unwrap(),
        Frame::fd(std_id(0x456), &fd64, true).unwrap(),
        Frame::fd(ext(0x1ABC_DEF0), &fd64[..48], false).unwrap(),
        Frame::classic(ext(0x100), &[]).unwrap(),
        Frame::fd(std_id(0x7FF), &fd64[..8], true).unwrap(),
    ];
    for f in &sent {
        plant.send(f).unwrap();
    }
    let logged = capture.stop();
    println!("candump -L of what we sent:\n{}", logged.join("\n"));
    assert_eq!(logged.len(), sent.len(), "{logged:?}");
    for (l, f) in logged.iter().zip(&sent) {
        let parts: Vec<&str> = l.split_whitespace().collect();
        assert_eq!(parts[1], VCAN, "{l}");
        // candump writes the flags the kernel holds (FDF, 4, is set on 6.x kernels), so the
        // text can differ from ours in the nibble: compare the parsed frame, and the rest of
        // the text exactly.
        let r = parse_line(l).unwrap_or_else(|e| panic!("{l}: {e}"));
        assert_eq!(r.frame, *f, "{l}");
        let (id, rest) = parts[2].split_once('#').unwrap();
        assert_eq!(id, f.can_id().to_string(), "{l}");
        if f.is_fd() {
            let flags = u8::from_str_radix(&rest[1..2], 16).unwrap();
            assert_eq!(flags & 1 != 0, f.bitrate_switch(), "{l}");
            assert_eq!(&rest[2..], hex(f.data()), "{l}");
        } else {
            assert_eq!(rest, hex(f.data()), "{l}");
        }
    }
    let path = log_dir().join("candump-vcan0-fd.log");
    std::fs::write(&path, logged.join("\n") + "\n").unwrap();
    assert_eq!(plant.counters().frames_out, sent.len() as u64);
}

#[test]
fn fd_frame_on_a_classic_mtu_vcan_is_a_counted_send_error() {
    let test = "fd_frame_on_a_classic_mtu_vcan_is_a_counted_send_error";
    let Some(_vcan) = kernel_can(test) else {
        return;
    };
    const IF: &str = "rpclassic0";
    let _ = socketcan::CanInterface::open(IF).map(|i| i.delete());
    let iface = match socketcan::CanInterface::create_vcan(IF, None) {
        Ok(i) => i,
        Err(e) => {
            assert!(!in_vm(), "cannot create {IF}: {e}");
            return not_run(test, &format!("cannot create a vcan ({e}; needs root)"));
        }
    };
    let _own = OwnVcan(IF);
    iface.set_mtu(socketcan::nl::Mtu::Standard).unwrap();
    iface.bring_up().unwrap();
    assert_eq!(interface_mtu(IF), 16);
    let mut reader = SocketCan::open(IF, &IdFilter::all()).unwrap();
    let mut plant = SocketCan::open(IF, &IdFilter::only(&[])).unwrap();
    assert_eq!(plant.mtu(), Some(16));
    let id = CanId::extended(0x18DA_F110).unwrap();
    let fd = Frame::fd(id, &[7; 64], true).unwrap();
    for _ in 0..3 {
        let err = plant.send(&fd).unwrap_err();
        assert!(
            matches!(err, SendError::FdUnsupported { mtu: Some(16) }),
            "{err:?}"
        );
        let msg = err.to_string();
        assert!(msg.contains("classic CAN only (MTU 16)"), "{msg}");
    }
    println!(
        "CAN FD frame on a classic-MTU vcan: {}",
        plant.send(&fd).unwrap_err()
    );
    // Classic frames, extended IDs included, still go out.
    let classic = Frame::classic(id, &[1, 2, 3]).unwrap();
    plant.send(&classic).unwrap();
    assert_eq!(frames(&recv_n(&mut reader, 1)), [classic]);
    let c = plant.counters();
    assert_eq!((c.fd_unsupported, c.frames_out, c.io_errors), (4, 1, 0));
}

#[test]
fn bench_runs_over_vcan0_when_it_exists() {
    let Some(_vcan) = kernel_can("bench_runs_over_vcan0_when_it_exists") else {
        return;
    };
    let capture = Capture::start(VCAN);
    let out = Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .args([
            "bench",
            "--duration",
            "0.5",
            "--connect-timeout",
            "30",
            "--json",
        ])
        .args(["--no-fifo", "--no-mlock", "--no-dma-latency"])
        .output()
        .expect("run rollplant bench");
    assert!(
        out.status.success(),
        "rollplant bench: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    println!(
        "rollplant bench: {}; {} of {} samples",
        r["bus"], r["ecu"]["samples"], r["ecu"]["expected_samples"]
    );
    assert_eq!(r["bus"], "socketcan vcan0 (vcan0 exists)");
    assert_eq!(r["ecu"]["complete"], true);
    let jumps = jumps_are_the_ecus_pauses(&r["plant"], &capture.stop());
    assert_eq!(rejected(&r["plant"]), jumps, "{}", r["plant"]);
}

#[path = "common/bus.rs"]
#[allow(dead_code)]
mod bus;

/// A bus-side candump that restarts when the interface goes away (candump exits on ENODEV), so
/// that its log shows the gap and the first frames after the interface's return.
struct RestartingCandump {
    child: std::process::Child,
    path: PathBuf,
}

impl RestartingCandump {
    fn start(path: PathBuf) -> Self {
        use std::os::unix::process::CommandExt;
        let out = std::fs::File::create(&path).unwrap();
        let child = Command::new("sh")
            .args([
                "-c",
                // Not faster: under emulation a tight restart loop starves the guest.
                &format!("while :; do candump -L -r 16777216 {VCAN} 2>/dev/null; sleep 0.05; done"),
            ])
            .stdout(out)
            .process_group(0)
            .spawn()
            .expect("sh and candump (can-utils)");
        Self { child, path }
    }

    /// Stops the loop and its candump; returns (wall-clock time s, id) of every frame.
    fn stop(mut self) -> Vec<(f64, u32)> {
        std::thread::sleep(Duration::from_millis(200));
        // SAFETY: kill(2) on the process group of a child we started.
        unsafe { libc::kill(-(self.child.id() as libc::pid_t), libc::SIGTERM) };
        let _ = self.child.wait();
        std::fs::read_to_string(&self.path)
            .unwrap()
            .lines()
            .filter_map(|l| {
                let r = parse_line(l).ok()?;
                Some((r.timestamp_ns as f64 * 1e-9, r.frame.can_id().raw()))
            })
            .collect()
    }
}

fn wall_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs_f64()
}

/// `rollplant run` on vcan0, commanded by an ECU thread (STEER_CMD at 1 ms with counter and
/// checksum, on the reconnecting transport too): vcan0 is set down and up, deleted and added
/// again, and an error frame reports bus-off. The plant keeps its loop; each disruption is one
/// outage, whose wall-clock span (from the plant's JSON) begins after the disruption did and
/// before the next, unless the outage before it was still going on when it began (then that
/// span covers both, and says so); the bus-side candump shows the gaps, and publishing resumes
/// within 200 ms of the interface's return, plus the longest stall the observer's own loop
/// measured meanwhile; steering timed out during each outage.
#[test]
fn plant_on_vcan0_survives_down_up_delete_readd_and_bus_off() {
    let test = "plant_on_vcan0_survives_down_up_delete_readd_and_bus_off";
    let Some(_vcan) = kernel_can(test) else {
        return;
    };
    let dir = log_dir();
    let capture = RestartingCandump::start(dir.join("interface-loss-vcan0.log"));
    std::thread::sleep(Duration::from_millis(300));
    let plant_log = dir.join("interface-loss-plant.log");
    let plant = start_plant(&["--candump", plant_log.to_str().unwrap()]);
    let stop_ecu = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let ecu = {
        let stop = std::sync::Arc::clone(&stop_ecu);
        std::thread::spawn(move || {
            let b = bus::Bus::new();
            let mut t = rollplant::can::transport::open_reconnecting(
                rollplant::can::transport::Interface::Socketcan,
                Some(VCAN),
                &only(&[]),
            )
            .unwrap();
            let mut counter = 0u64;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let _ = t.send(&b.steer(2.0, counter));
                counter += 1;
                while let Ok(Some(_)) = t.recv() {}
                std::thread::sleep(Duration::from_millis(1));
            }
            t.outages()
        })
    };
    // An observer with its own reconnecting socket that retries every 2 ms (not the plant's
    // 100 ms), so that it is back before the plant and sees the plant's first frames.
    let observer = {
        let stop = std::sync::Arc::clone(&stop_ecu);
        std::thread::spawn(move || {
            let plant_ids = only(&[0x200, 0x201, 0x202, 0x203, 0x204, 0x205, 0x206]);
            let first = Box::new(SocketCan::open(VCAN, &plant_ids).unwrap());
            let opener: rollplant::can::transport::Opener = Box::new(move || {
                let carrier = std::fs::read_to_string(format!("/sys/class/net/{VCAN}/carrier"));
                if !carrier.is_ok_and(|c| c.trim() == "1") {
                    return Err(OpenError::ChannelRequired(
                        rollplant::can::transport::Interface::Socketcan,
                    ));
                }
                Ok(Box::new(SocketCan::open(VCAN, &plant_ids)?) as Box<dyn Transport>)
            });
            let mut t = rollplant::can::transport::Reconnecting::new(
                first,
                opener,
                Duration::from_millis(2),
            )
            .unwrap();
            // Its own loop's stalls (wall-clock end, length, s): what the machine did to a
            // thread that only sleeps 0.5 ms at a time, as the plant's helper does 100 ms.
            let (mut times, mut stalls) = (Vec::new(), Vec::new());
            let mut last = wall_s();
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let now = wall_s();
                if now - last > 0.005 {
                    stalls.push((now, now - last));
                }
                last = now;
                match t.recv() {
                    Ok(Some(r)) if matches!(r.event, Event::Frame(_)) => times.push(
                        r.timestamp
                            .unwrap()
                            .duration_since(std::time::UNIX_EPOCH)
                            .unwrap()
                            .as_secs_f64(),
                    ),
                    Ok(Some(_)) => {}
                    _ => std::thread::sleep(Duration::from_micros(500)),
                }
            }
            (times, stalls)
        })
    };
    // A panic below stops the threads and the plant, so that they do not go on sending on
    // vcan0 into the tests that run after this one (a red run of this test once failed three
    // others with its STEER_CMD frames).
    let _cleanup = Cleanup {
        stop: std::sync::Arc::clone(&stop_ecu),
        pid: plant.id() as libc::pid_t,
    };
    wait_until_the_plant_publishes("the plant that loses its interface");
    let mut returns = Vec::new();
    std::thread::sleep(Duration::from_millis(500));
    // Bus-off as a controller reports it: CAN_ERR_BUSOFF (0x040) in an error frame. vcan has a
    // carrier throughout: the interface is back once cansend has sent it, and the plant is
    // back with its first reopen, 100 ms later.
    let lost_at = wall_s();
    run("cansend", &[VCAN, "20000040#0000000000000000"]);
    returns.push(("bus-off", lost_at, wall_s()));
    std::thread::sleep(Duration::from_millis(1500));
    let lost_at = wall_s();
    run("ip", &["link", "set", VCAN, "down"]);
    std::thread::sleep(Duration::from_millis(500));
    run("ip", &["link", "set", VCAN, "up"]);
    returns.push(("down/up", lost_at, wall_s()));
    std::thread::sleep(Duration::from_millis(2000));
    let lost_at = wall_s();
    run("ip", &["link", "del", VCAN]);
    std::thread::sleep(Duration::from_millis(500));
    run("ip", &["link", "add", "dev", VCAN, "type", "vcan"]);
    run("ip", &["link", "set", "up", VCAN]);
    returns.push(("del/add", lost_at, wall_s()));
    std::thread::sleep(Duration::from_millis(1500));
    // SAFETY: kill(2) on the pid of a child we started and have not reaped.
    unsafe { libc::kill(plant.id() as libc::pid_t, libc::SIGINT) };
    let out = plant.wait_with_output().unwrap();
    stop_ecu.store(true, std::sync::atomic::Ordering::Relaxed);
    let ecu_outages = ecu.join().unwrap();
    let (plant_frames, observer_stalls) = observer.join().unwrap();
    let frames = capture.stop();
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("rollplant run stderr:\n{stderr}");
    assert!(
        out.status.success(),
        "rollplant run: {}\n{stderr}",
        out.status
    );
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let o = &s["outages"];
    println!("plant outages: {o}\nECU outages: {ecu_outages:?}");
    assert_eq!(o["ongoing"], false, "{o}");
    // The outages' wall-clock spans, each matched to the disruption it began in.
    let spans: Vec<(f64, f64, String)> = o["spans"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| {
            (
                x["lost_at_s"].as_f64().unwrap(),
                x["back_at_s"].as_f64().unwrap(),
                x["cause"].as_str().unwrap().to_owned(),
            )
        })
        .collect();
    assert_eq!(spans.len() as u64, o["count"].as_u64().unwrap(), "{o}");
    let starts: Vec<f64> = returns.iter().map(|r| r.1).collect();
    let began_in = |t: f64| starts.iter().rposition(|&s| s <= t);
    assert!(
        spans.iter().all(|sp| began_in(sp.0).is_some()),
        "an outage before the first disruption: {o}"
    );
    let mut back_of = Vec::new();
    for (i, (what, lost_at, _)) in returns.iter().enumerate() {
        let own: Vec<_> = spans
            .iter()
            .filter(|sp| began_in(sp.0) == Some(i))
            .collect();
        let back = match own[..] {
            [sp] => sp.1,
            [] => {
                // No outage of its own: the one before it was still going on.
                let covering = spans
                    .iter()
                    .find(|sp| sp.0 <= *lost_at && sp.1 > *lost_at)
                    .unwrap_or_else(|| panic!("{what}: no outage began or was going on: {o}"));
                println!(
                    "{what}: the plant was still reopening after the previous outage ({covering:?})"
                );
                covering.1
            }
            _ => panic!("{what}: {} outages began, one expected: {o}", own.len()),
        };
        back_of.push(back);
    }
    assert!(
        s["faults_seen"].as_str().unwrap().contains("BusLost"),
        "{s}"
    );
    // The loop went on through the outages (under emulation it cannot keep time: it skips
    // releases, and wall time is what counts).
    let ticks = s["ticks"].as_u64().unwrap() + s["skipped_releases"].as_u64().unwrap();
    let wall = s["wall_time_s"].as_f64().unwrap();
    assert!(ticks as f64 >= wall * 1e3 * 0.99, "{s}");
    // Steering fell back on each outage (a timeout each) and came back after it.
    let timeouts = count(&s["timeouts"], "STEER_CMD");
    assert!(timeouts >= spans.len() as u64, "{s}");
    // The longest stall of the observer's loop that overlapped [from, to].
    let stalled = |from: f64, to: f64| {
        observer_stalls
            .iter()
            .filter(|(end, gap)| *end >= from && end - gap <= to)
            .map(|(_, gap)| *gap)
            .fold(0.0, f64::max)
    };
    // The plant's frames (0x200-0x206) as the bus-side candump saw them: the gaps.
    let logged: Vec<f64> = frames
        .iter()
        .filter(|(_, id)| (0x200..=0x206).contains(id))
        .map(|(t, _)| *t)
        .collect();
    // (Under emulation the plant skips many releases: far fewer than 7 frames a tick.)
    assert!(
        plant_frames.len() > 1_000,
        "{} plant frames",
        plant_frames.len()
    );
    for ((what, lost_at, back_at), plant_back) in returns.into_iter().zip(back_of) {
        let last_before = plant_frames
            .iter()
            .copied()
            .filter(|t| *t <= lost_at + 0.05)
            .fold(f64::NAN, f64::max);
        let first_after = plant_frames
            .iter()
            .copied()
            .find(|t| *t > back_at)
            .unwrap_or_else(|| panic!("{what}: no plant frame after the interface came back"));
        // The longest silence overlapping the outage, in the candump log and as the observer
        // saw it.
        let gap_in = |times: &[f64]| {
            times
                .windows(2)
                .filter(|w| w[1] >= lost_at && w[0] <= back_at + 0.3)
                .map(|w| w[1] - w[0])
                .fold(0.0, f64::max)
        };
        let (gap, seen_gap) = (gap_in(&logged), gap_in(&plant_frames));
        let resumed_ms = (first_after - back_at) * 1e3;
        let stall_ms = stalled(back_at, first_after) * 1e3;
        println!(
            "{what}: lost at {lost_at:.3}, back at {back_at:.3} (wall clock s), the plant back at {plant_back:.3}; bus gap {:.0} ms in the candump log ({:.0} ms seen by the observer), publishing resumed {resumed_ms:.1} ms after the interface's return (last frame {:.1} ms after the loss began; the observer's loop stalled up to {stall_ms:.1} ms meanwhile)",
            gap * 1e3,
            seen_gap * 1e3,
            (last_before - lost_at) * 1e3
        );
        if what == "bus-off" {
            // The interface never left: the silence is the one reopen period, plus what the
            // machine's stalls added to it (as the observer's loop measured them).
            let slack = 0.2 + stalled(lost_at, first_after);
            assert!(
                (0.09..=0.1 + slack).contains(&seen_gap),
                "{what}: {seen_gap} s (stalls explain up to {slack} s beyond the 100 ms reopen)"
            );
            assert!(
                gap >= 0.09,
                "{what}: the candump log shows the gap ({gap} s)"
            );
        } else {
            assert!(
                resumed_ms <= 200.0 + stall_ms,
                "{what}: resumed after {resumed_ms} ms (200 ms and the {stall_ms} ms the observer's loop stalled)"
            );
            // The interface was away for at least the 500 ms between the two commands.
            assert!(
                gap >= 0.45,
                "{what}: the candump log shows the gap ({gap} s)"
            );
            assert!(
                seen_gap >= 0.45,
                "{what}: the observer saw the gap ({seen_gap} s)"
            );
        }
    }
}

/// FAULT_CTRL by can-utils' cansend through the plant's kernel ID filter: with
/// `--allow-fault-injection` a stuck RollAngle of 7.5 deg (slot 0, until cleared) shows in the
/// ROLL_STATE frames candump sees; without it the plant refuses and counts both frames and
/// publishes its own roll.
#[test]
fn fault_ctrl_by_cansend_reaches_the_plant_through_its_kernel_filter() {
    let test = "fault_ctrl_by_cansend_reaches_the_plant_through_its_kernel_filter";
    let Some(_vcan) = kernel_can(test) else {
        return;
    };
    // Page What: slot 0, Kind 6 (Stuck), Target 0 (roll_angle_deg), Value 7.5f32 (0x40F00000).
    // Page When: slot 0, Start 0, Duration 0 (until cleared).
    let what = "110#0006000000 00F040".replace(' ', "");
    let when = "110#0800000000000000";
    // RollAngle 7.5 deg in 0.005 deg steps: raw 1500, bytes DC 05.
    let stuck = |bus: &[String]| {
        bus.iter()
            .filter_map(|l| parse_line(l).ok())
            .filter(|r| r.frame.id() == 0x200)
            .filter(|r| r.frame.data()[..2] == [0xDC, 0x05])
            .count()
    };
    for allow in [true, false] {
        let capture = Capture::start(VCAN);
        let plant = start_plant(if allow {
            &["--allow-fault-injection"]
        } else {
            &[]
        });
        // Once the plant publishes (its socket and filter are in place), the two frames.
        let mut bus = Vec::new();
        let deadline = Instant::now() + Duration::from_secs(30);
        while !bus.iter().any(|l: &String| l.contains(" 200#")) {
            assert!(
                Instant::now() < deadline,
                "no ROLL_STATE from the plant in 30 s"
            );
            if let Ok(l) = capture.lines.recv_timeout(Duration::from_millis(100)) {
                bus.push(l);
            }
        }
        run("cansend", &[VCAN, &what]);
        run("cansend", &[VCAN, when]);
        std::thread::sleep(Duration::from_millis(500));
        let summary = stop_plant(plant);
        bus.extend(capture.stop());
        let (applied, refused) = (
            summary["fault_ctrl"]["applied"].as_u64().unwrap(),
            summary["fault_ctrl"]["refused"].as_u64().unwrap(),
        );
        println!(
            "allow {allow}: {} ROLL_STATE frames at 7.5 deg; fault_ctrl {}",
            stuck(&bus),
            summary["fault_ctrl"]
        );
        if allow {
            assert_eq!((applied, refused), (2, 0));
            // ROLL_STATE every 1 ms for the 0.5 s after the frames: under emulation the loop
            // keeps far less than every tick, so at least 50 frames.
            assert!(stuck(&bus) >= 50, "{} frames at 7.5 deg", stuck(&bus));
        } else {
            assert_eq!((applied, refused), (0, 2));
            assert_eq!(stuck(&bus), 0);
        }
    }
}
