//! `rollplant run` over udp_multicast survives the loss of its network interface: with the veth
//! that carries python-can's default IPv6 group deleted and created again (`ip link del` / `add`,
//! as a USB adapter is unplugged and plugged back; in a private network namespace, see
//! common/netns.rs), the plant keeps its loop, raises BusLost, reopens every 100 ms without
//! blocking the loop and resumes publishing once the interface is back; the summary counts the
//! outage. (SocketCAN: tests/kernel_can.rs, in the VM.)
//!
//! A link that only goes down (`ip link set down`, carrier lost) while a route to the group
//! remains gives no send error at all (measured here: the datagrams go out over the veth's other
//! end); the plant cannot see that, and this test does not pretend it does.

mod common;

use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime};

use common::bus::Bus;
use common::netns;
use rollplant::bus::FaultBits;
use rollplant::can::Frame;
use rollplant::can::transport::{Event, IdFilter, Interface, open};
use rollplant::plant::faults_from_values;

fn ip(args: &[&str]) {
    let st = Command::new("ip")
        .args(args)
        .status()
        .expect("ip (iproute2)");
    assert!(st.success(), "ip {args:?}: {st}");
}

/// Listens on the default group in its own thread, reopening after each `reopen` message (its
/// own socket loses the group when the link goes down: it retries every millisecond until the
/// link is back, and sends when it rejoined on `rejoined`); sends each frame with its arrival
/// time.
fn listener(
    reopen: mpsc::Receiver<()>,
    rejoined: mpsc::Sender<SystemTime>,
    frames: mpsc::Sender<(SystemTime, Frame)>,
) {
    std::thread::spawn(move || {
        let mut bus = open(Interface::UdpMulticast, None, &IdFilter::all()).unwrap();
        loop {
            match reopen.try_recv() {
                Ok(()) => {
                    let deadline = Instant::now() + Duration::from_secs(5);
                    bus = loop {
                        match open(Interface::UdpMulticast, None, &IdFilter::all()) {
                            Ok(b) => break b,
                            Err(e) if Instant::now() > deadline => panic!("listener: {e}"),
                            Err(_) => std::thread::sleep(Duration::from_millis(1)),
                        }
                    };
                    let _ = rejoined.send(SystemTime::now());
                }
                Err(mpsc::TryRecvError::Disconnected) => return,
                Err(mpsc::TryRecvError::Empty) => {}
            }
            match bus.recv() {
                Ok(Some(r)) => {
                    if let Event::Frame(f) = r.event {
                        let _ = frames.send((r.timestamp.unwrap_or_else(SystemTime::now), f));
                    }
                }
                _ => std::thread::sleep(Duration::from_micros(200)),
            }
        }
    });
}

#[test]
fn udp_multicast_run_survives_its_interface_being_deleted_and_added_again() {
    let test = "udp_multicast_run_survives_its_interface_being_deleted_and_added_again";
    if !netns::enter(test) {
        return;
    }
    let (reopen_tx, reopen_rx) = mpsc::channel();
    let (rejoined_tx, rejoined) = mpsc::channel();
    let (frames_tx, frames) = mpsc::channel();
    listener(reopen_rx, rejoined_tx, frames_tx);
    let plant = Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .args([
            "run",
            "--interface",
            "udp_multicast",
            "--duration",
            "4",
            "--json",
        ])
        .args(["--no-fifo", "--no-mlock", "--no-dma-latency"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start rollplant run");
    std::thread::sleep(Duration::from_millis(1000));
    let down_at = SystemTime::now();
    ip(&["link", "del", "rp0"]);
    std::thread::sleep(Duration::from_millis(800));
    // Back, as common/netns.rs made it.
    ip(&["link", "add", "rp0", "type", "veth", "peer", "name", "rp1"]);
    let st = Command::new("sysctl")
        .args([
            "-qw",
            "net.ipv6.conf.rp0.accept_dad=0",
            "net.ipv6.conf.rp1.accept_dad=0",
        ])
        .status()
        .unwrap();
    assert!(st.success());
    ip(&[
        "-6",
        "addr",
        "add",
        "fd00:726f:6c6c::1/64",
        "dev",
        "rp0",
        "nodad",
    ]);
    ip(&["link", "set", "rp1", "up"]);
    ip(&["link", "set", "rp0", "up"]);
    // The listener rejoins as soon as the kernel lets it (it retries every millisecond; the
    // plant every 100 ms).
    reopen_tx.send(()).unwrap();
    // The link is back when the kernel says so (the veth comes up asynchronously).
    let deadline = Instant::now() + Duration::from_secs(2);
    // (/sys shows the host's namespace here: ask `ip`.)
    let is_up = || {
        let out = Command::new("ip")
            .args(["-br", "link", "show", "rp0"])
            .output()
            .unwrap();
        String::from_utf8_lossy(&out.stdout)
            .split_whitespace()
            .nth(1)
            == Some("UP")
    };
    while !is_up() {
        assert!(Instant::now() < deadline, "rp0 did not come up");
        std::thread::sleep(Duration::from_millis(1));
    }
    let up_at = SystemTime::now();
    let rejoined_at = rejoined
        .recv_timeout(Duration::from_secs(6))
        .expect("the listener rejoined the group");
    let out = plant.wait_with_output().unwrap();
    drop(reopen_tx);
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stderr}");
    assert!(out.status.success(), "rollplant run: {}", out.status);
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let o = &s["outages"];
    println!("outages: {o}");
    assert!(o["count"].as_u64().unwrap() >= 1, "{s}");
    assert_eq!(o["ongoing"], false, "{o}");
    assert!(
        s["faults_seen"].as_str().unwrap().contains("BusLost"),
        "{s}"
    );
    // The loop kept its time through the outage: every release of the 4 s ran, or was skipped
    // by a re-anchoring that a stall of the loop longer than the catch-up bound (50 ms, the
    // default `loop.max_catch_up_s`) explains.
    let (ticks, skipped) = (
        s["ticks"].as_u64().unwrap(),
        s["skipped_releases"].as_u64().unwrap(),
    );
    assert!(ticks + skipped >= 3_990, "{s}");
    let stalls = common::explain::stalls_of(&s);
    println!(
        "ticks {ticks}, skipped releases {skipped}, longest loop stall {:.1} ms",
        stalls.longest_ms()
    );
    assert!(
        skipped == 0 || stalls.longer_than(0.05) > 0,
        "{skipped} releases skipped, yet no stall of the loop was longer than 50 ms: {s}"
    );
    let received: Vec<(SystemTime, Frame)> = frames.try_iter().collect();
    let times: Vec<SystemTime> = received.iter().map(|(t, _)| *t).collect();
    // The first PLANT_HEALTH after the interface's return says BusLost (its window held the
    // outage); none before the loss did.
    let bus = Bus::new();
    let health = |f: &Frame| {
        let (name, v) = bus.output(f)?;
        (name == "PLANT_HEALTH").then(|| faults_from_values(&v).contains(FaultBits::BUS_LOST))
    };
    let before_loss: Vec<bool> = received
        .iter()
        .filter(|(t, _)| *t < down_at)
        .filter_map(|(_, f)| health(f))
        .collect();
    assert!(
        before_loss.len() >= 5 && before_loss.iter().all(|l| !l),
        "{before_loss:?}"
    );
    // The first PLANT_HEALTH after the plant reopened says BusLost (its window held the
    // outage's last ticks). The listener sees it if it rejoined before the plant was back: then
    // its first frames came only once the plant published again, after a silence. If frames
    // were already flowing when it rejoined (the plant reopened first; the listener's thread
    // measured as late as that), that PLANT_HEALTH may have gone by unseen: only a later
    // BusLost-free one is then judged, never a missing BusLost.
    let after_rejoin: Vec<&(SystemTime, Frame)> =
        received.iter().filter(|(t, _)| *t >= rejoined_at).collect();
    let silence_ms = after_rejoin
        .first()
        .map(|(t, _)| {
            t.duration_since(rejoined_at)
                .unwrap_or_default()
                .as_secs_f64()
                * 1e3
        })
        .expect("frames after the listener rejoined");
    let first_health_after = after_rejoin.iter().find_map(|(_, f)| health(f));
    println!(
        "the listener rejoined {:.1} ms after the link was up; its first frame came {silence_ms:.1} \
         ms later; first PLANT_HEALTH after it: BusLost {first_health_after:?}",
        rejoined_at
            .duration_since(up_at)
            .map_or_else(|e| -e.duration().as_secs_f64(), |d| d.as_secs_f64())
            * 1e3
    );
    if silence_ms > 2.0 {
        assert_eq!(
            first_health_after,
            Some(true),
            "BusLost in PLANT_HEALTH after the outage"
        );
    } else {
        println!("the plant was back before the listener: its first PLANT_HEALTH not judged");
    }
    let before = times.iter().filter(|t| **t < down_at).count();
    let first_after = times
        .iter()
        .filter(|t| **t >= up_at)
        .min()
        .expect("frames after the link came back");
    let resumed_ms = first_after.duration_since(up_at).unwrap().as_secs_f64() * 1e3;
    let longest = o["longest_s"].as_f64().unwrap();
    println!(
        "interface gone 800 ms: plant outage {:.0} ms (longest), first frame {resumed_ms:.1} ms after the link was up; {before} frames before",
        longest * 1e3
    );
    assert!(before > 500);
    assert!(
        resumed_ms <= 200.0,
        "resumed {resumed_ms} ms after the link was up"
    );
}
