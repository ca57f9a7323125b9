//! `run --plotjuggler HOST:PORT`: one JSON datagram per sample, received on a local UDP socket:
//! the fields PlotJuggler's JSON parser would plot, one per sample at `--foxglove-rate` for every
//! tick of the run, time-stamped on the model's time grid.

mod common;

use rollplant::commands::run::RunArgs;
use serde_json::Value;
use std::net::UdpSocket;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

#[test]
fn one_datagram_per_sample_with_the_plant_values() {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    socket2::SockRef::from(&socket)
        .set_recv_buffer_size(4 << 20)
        .unwrap();
    socket
        .set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let addr = socket.local_addr().unwrap().to_string();
    let channel = format!("live-pj-{}", std::process::id());
    let args = common::args_of::<RunArgs>([
        "run",
        "--interface",
        "virtual",
        "--channel",
        &channel,
        "--speed-kmh",
        "75",
        "--duration",
        "1.5",
        "--foxglove-rate",
        "50",
        "--plotjuggler",
        &addr,
    ]);
    let plant = std::thread::spawn(move || {
        rollplant::commands::run::run(&args, Arc::new(AtomicBool::new(false)), |_| {}).unwrap()
    });
    let mut got = Vec::new();
    let mut buf = [0u8; 65536];
    // Receive until the run has ended and nothing more comes.
    loop {
        match socket.recv(&mut buf) {
            Ok(n) => got.push(serde_json::from_slice::<Value>(&buf[..n]).unwrap()),
            Err(_) if plant.is_finished() => break,
            Err(_) => {}
        }
    }
    let summary = plant.join().unwrap();
    let pj = summary
        .live
        .plotjuggler
        .as_ref()
        .expect("a PlotJuggler summary");
    println!("{}", summary.text());
    assert_eq!(pj.dropped, 0, "the stream fell behind");
    assert_eq!(pj.errors, 0);
    let ticks = summary.timing.ticks;
    assert_eq!(
        got.len() as u64,
        ticks.div_ceil(20),
        "one per 20 ticks of {ticks}"
    );
    assert_eq!(got.len() as u64, pj.written);
    for (k, m) in got.iter().enumerate() {
        // Running from the start with no ECU: model time advances 1 ms per tick, and tick n
        // publishes the state after its step, at (n + 1) ms.
        let t = m["timestamp"].as_f64().unwrap();
        assert!(
            (t - (0.02 * k as f64 + 0.001)).abs() < 1e-9,
            "sample {k} at {t} s"
        );
        assert_eq!(m["state"]["tick"].as_u64(), Some(20 * k as u64));
        assert_eq!(m["state"]["time_s"].as_f64(), Some(t));
        let speed = m["state"]["speed_kmh"].as_f64().unwrap();
        assert!((speed - 75.0).abs() < 1e-6, "{speed} km/h");
        assert!(
            m["state"]["roll_deg"].as_f64().unwrap().abs() < 1e-6,
            "straight ahead"
        );
        for w in ["load_fl_n", "load_fr_n", "load_rl_n", "load_rr_n"] {
            assert!(m["wheels"][w].as_f64().unwrap() > 1000.0, "{w}");
        }
        assert_eq!(m["inputs"]["bar_mode"], "passive");
        assert_eq!(m["status"]["mode"], "running");
    }
    // No ECU: the steering command is waiting for its first frame, not timed out.
    let last = got.last().unwrap();
    assert_eq!(last["inputs"]["steer_timed_out"], false);
    assert_eq!(last["status"]["faults"], Value::Array(Vec::new()));
}

#[test]
fn a_bad_address_is_refused() {
    let e = rollplant::live::plotjuggler::PlotJuggler::connect("nonsense")
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("not a HOST:PORT"), "{e}");
}
