//! The live server (`--foxglove`) against clients written from the public Foxglove WebSocket
//! protocol specification, not the SDK:
//! - a viewer in Python (`websockets`, tests/python/foxglove_client.py) during a `bench` run:
//!   serverInfo, every topic advertised with its schema, `/vehicle/state` at the configured rate
//!   for the whole run with the CSV's values, `/tf` and `/vehicle/scene` consistent with it;
//! - a viewer that connects, subscribes to everything and never reads (a raw socket, by hand
//!   here): the loop's step time stays that of runs without it (same sitting), it ends
//!   on time, and the server drops and counts.

mod common;

use rollplant::commands::bench::{BenchArgs, BenchReport, run_bench};
use serde_json::Value;
use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::net::TcpStream;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

const TOPICS: [(&str, &str); 7] = [
    ("/vehicle/state", "rollplant.VehicleState"),
    ("/vehicle/wheels", "rollplant.VehicleWheels"),
    ("/vehicle/inputs", "rollplant.VehicleInputs"),
    ("/plant/status", "rollplant.PlantStatus"),
    ("/can/frames", "rollplant.CanFrame"),
    ("/vehicle/scene", "foxglove.SceneUpdate"),
    ("/tf", "foxglove.FrameTransform"),
];

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn bench(channel: &str, extra: &[&str]) -> BenchReport {
    let mut argv = vec!["bench", "--interface", "virtual", "--channel", channel];
    argv.extend_from_slice(extra);
    let args = common::args_of::<BenchArgs>(argv);
    run_bench(&args, Arc::new(AtomicBool::new(false)), |s| {
        eprintln!("{s}")
    })
    .unwrap()
}

fn csv_rows(path: &std::path::Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

#[test]
fn a_viewer_gets_every_topic_and_the_plants_values_at_the_rate() {
    let dir = std::env::temp_dir().join(format!("rollplant-live-fox-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("run.csv");
    let port = free_port();
    let addr = format!("127.0.0.1:{port}");
    // The viewer starts first and retries until the server listens, so it sees the run from
    // its first samples. Subscription ids are the client's own (7, 9, 11, 13).
    let viewer = std::process::Command::new(common::python())
        .arg(common::repo().join("tests/python/foxglove_client.py"))
        .arg(format!("ws://{addr}"))
        .arg("60")
        .args([
            "/vehicle/state=7",
            "/tf=9",
            "/vehicle/scene=11",
            "/vehicle/wheels=13",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn the python viewer");
    let mut viewer = viewer;
    let mut stderr = std::io::BufReader::new(viewer.stderr.take().unwrap());
    let mut line = String::new();
    std::io::BufRead::read_line(&mut stderr, &mut line).unwrap();
    assert_eq!(
        line.trim(),
        "ready",
        "the viewer did not start (is `websockets` installed? run scripts/python-env.sh)"
    );
    let stderr = std::thread::spawn(move || {
        let mut rest = String::new();
        let _ = stderr.read_to_string(&mut rest);
        rest
    });
    let rate = 100.0;
    let report = bench(
        &format!("live-fox-{}", std::process::id()),
        &[
            "--duration",
            "3",
            "--foxglove",
            &addr,
            "--foxglove-rate",
            "100",
            "--plant-csv",
            csv.to_str().unwrap(),
        ],
    );
    println!("{}", report.text());
    let out = viewer.wait_with_output().unwrap();
    let stderr = stderr.join().unwrap();
    assert!(out.status.success(), "the viewer failed:\n{stderr}");
    let got: Value = serde_json::from_slice(&out.stdout).unwrap();

    // The handshake picked the protocol's subprotocol; serverInfo first, then advertise.
    assert_eq!(got["subprotocol"], "foxglove.websocket.v1");
    let info = &got["serverInfo"];
    assert_eq!(info["op"], "serverInfo");
    assert!(info["name"].as_str().unwrap().starts_with("rollplant"));
    assert!(info["capabilities"].is_array());
    assert_eq!(got["advertise"]["op"], "advertise");
    let channels = got["advertise"]["channels"].as_array().unwrap();
    assert_eq!(channels.len(), TOPICS.len());
    for (topic, schema_name) in TOPICS {
        let c = channels
            .iter()
            .find(|c| c["topic"] == topic)
            .unwrap_or_else(|| panic!("{topic} not advertised"));
        assert!(c["id"].is_u64());
        assert_eq!(c["encoding"], "json", "{topic}");
        assert_eq!(c["schemaEncoding"], "jsonschema", "{topic}");
        assert_eq!(c["schemaName"], schema_name, "{topic}");
        let schema: Value = serde_json::from_str(c["schema"].as_str().unwrap()).unwrap();
        assert!(schema["properties"].is_object(), "{topic}: {schema}");
    }
    assert!(
        got["others"].as_array().unwrap().is_empty(),
        "{}",
        got["others"]
    );

    let mut by_sub: BTreeMap<u64, Vec<(u64, Value)>> = BTreeMap::new();
    for m in got["messages"].as_array().unwrap() {
        by_sub
            .entry(m[0].as_u64().unwrap())
            .or_default()
            .push((m[1].as_u64().unwrap(), m[2].clone()));
    }
    assert_eq!(
        by_sub.keys().copied().collect::<Vec<_>>(),
        [7, 9, 11, 13],
        "messages only for the subscriptions, by their ids"
    );
    let state = &by_sub[&7];

    // At the rate for the whole run: one sample every 10 ticks, none missing from the first
    // received to the last, and about rate x duration of them (the viewer may connect a few
    // samples late; the loop may end a tick early or late).
    let ticks = report.plant.timing.ticks;
    let expected = ticks as f64 / (1000.0 / rate);
    let n = state.len() as f64;
    println!(
        "{n} /vehicle/state messages, {expected:.1} expected ({ticks} ticks), ticks {} to {}",
        state[0].1["tick"],
        state.last().unwrap().1["tick"]
    );
    assert!(
        (n - expected).abs() <= 0.03 * expected,
        "{n} messages, {expected:.1} expected"
    );
    for w in state.windows(2) {
        assert_eq!(
            w[1].1["tick"].as_u64().unwrap() - w[0].1["tick"].as_u64().unwrap(),
            10,
            "a sample missing"
        );
        assert!(w[1].0 > w[0].0, "timestamps increase");
    }
    // Timestamps are wall-clock ns, 10 ms apart on average.
    let span_s = (state.last().unwrap().0 - state[0].0) as f64 * 1e-9;
    let span_ticks = (state.last().unwrap().1["tick"].as_u64().unwrap()
        - state[0].1["tick"].as_u64().unwrap()) as f64
        * 1e-3;
    assert!(
        (span_s - span_ticks).abs() < 0.05,
        "{span_s} s over {span_ticks} s of ticks"
    );
    let now_ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64;
    assert!(now_ns - state[0].0 < 120_000_000_000, "a wall-clock time");

    // The values are the plant's: the CSV row of the same tick.
    let rows = csv_rows(&csv);
    let mut moving = 0;
    for (_, m) in state {
        let row = &rows[m["tick"].as_u64().unwrap() as usize];
        let close = |key: &str, col: usize, tol: f64| {
            let v = m[key].as_f64().unwrap();
            assert!((v - row[col]).abs() <= tol, "{key} {v} vs CSV {}", row[col]);
        };
        close("time_s", 0, 5e-5);
        close("roll_deg", 2, 5e-6);
        close("roll_rate_dps", 3, 5e-6);
        close("lateral_accel_mps2", 5, 5e-6);
        close("speed_kmh", 6, 5e-5);
        close("yaw_rate_dps", 8, 5e-6);
        moving += usize::from(m["roll_deg"].as_f64().unwrap().abs() > 1.0);
    }
    assert!(moving > 0, "the run rolled");

    // /tf: world -> body, one per sample, with the state's roll; the scene: the body box and
    // one load arrow per wheel, as long as the wheel's load says.
    let tf = &by_sub[&9];
    let scene = &by_sub[&11];
    let wheels = &by_sub[&13];
    assert_eq!(tf.len(), state.len());
    assert_eq!(scene.len(), state.len());
    assert_eq!(wheels.len(), state.len());
    for ((s, t), (sc, w)) in state.iter().zip(tf).zip(scene.iter().zip(wheels)) {
        assert_eq!(s.0, t.0);
        assert_eq!(s.0, sc.0);
        assert_eq!(t.1["parent_frame_id"], "world");
        assert_eq!(t.1["child_frame_id"], "body");
        let q = &t.1["rotation"];
        let (qw, qx, qy, qz) = (
            q["w"].as_f64().unwrap(),
            q["x"].as_f64().unwrap(),
            q["y"].as_f64().unwrap(),
            q["z"].as_f64().unwrap(),
        );
        let roll = (2.0 * (qw * qx + qy * qz))
            .atan2(1.0 - 2.0 * (qx * qx + qy * qy))
            .to_degrees();
        let want = s.1["roll_deg"].as_f64().unwrap();
        assert!((roll - want).abs() < 1e-6, "tf roll {roll} vs {want}");
        let entities = sc.1["entities"].as_array().unwrap();
        let body = entities.iter().find(|e| e["id"] == "body").unwrap();
        assert_eq!(body["frame_id"], "body");
        assert_eq!(body["cubes"].as_array().unwrap().len(), 1);
        let arrows = entities.iter().find(|e| e["id"] == "wheels").unwrap()["arrows"]
            .as_array()
            .unwrap()
            .clone();
        assert_eq!(arrows.len(), 4);
        for (a, key) in arrows
            .iter()
            .zip(["load_fl_n", "load_fr_n", "load_rl_n", "load_rr_n"])
        {
            let len = a["shaft_length"].as_f64().unwrap();
            let load = w.1[key].as_f64().unwrap();
            assert!((len - load * rollplant::live::scene::ARROW_M_PER_N).abs() < 1e-9);
        }
    }
    let trajectories: Vec<&Value> = scene
        .iter()
        .flat_map(|(_, m)| m["entities"].as_array().unwrap())
        .filter(|e| e["id"] == "trajectory")
        .collect();
    assert!(
        trajectories.len() >= 5,
        "the trajectory is re-sent every 0.5 s"
    );
    let last = trajectories.last().unwrap()["lines"][0]["points"]
        .as_array()
        .unwrap();
    assert!(last.len() >= 25, "a point every 0.1 s: {}", last.len());

    let fox = report
        .plant
        .live
        .foxglove
        .as_ref()
        .expect("a foxglove summary");
    assert!(fox.clients >= 1);
    assert_eq!(fox.dropped, 0, "a reading viewer loses nothing");
    assert_eq!(
        fox.written as usize,
        got["messages"].as_array().unwrap().len()
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A viewer that does the WebSocket handshake and subscribes to every channel (by hand, per RFC
/// 6455 and the protocol spec), with a 4 KiB receive buffer, and then never reads.
fn stalled_viewer(addr: &str) -> TcpStream {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    let stream = loop {
        let socket =
            socket2::Socket::new(socket2::Domain::IPV4, socket2::Type::STREAM, None).unwrap();
        socket.set_recv_buffer_size(4096).unwrap();
        let to: std::net::SocketAddr = addr.parse().unwrap();
        match socket.connect(&to.into()) {
            Ok(()) => break TcpStream::from(socket),
            Err(_) if std::time::Instant::now() < deadline => {
                std::thread::sleep(std::time::Duration::from_millis(10))
            }
            Err(e) => panic!("cannot connect to {addr}: {e}"),
        }
    };
    let mut s = stream;
    write!(
        s,
        "GET / HTTP/1.1\r\nHost: {addr}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\
         Sec-WebSocket-Protocol: foxglove.websocket.v1\r\n\r\n"
    )
    .unwrap();
    // The response headers, byte by byte so nothing after them is consumed.
    let mut head = Vec::new();
    let mut b = [0u8];
    while !head.ends_with(b"\r\n\r\n") {
        s.read_exact(&mut b).unwrap();
        head.push(b[0]);
    }
    let head = String::from_utf8(head).unwrap();
    assert!(head.starts_with("HTTP/1.1 101"), "{head}");
    assert!(head.contains("s3pPLMBiTxaQ9kYGzzhZRbK+xOo="), "{head}");
    // Subscribe to channels 1..=7 (the server's ids: the topic's index plus one).
    let subs: Vec<Value> = (1..=7)
        .map(|c| serde_json::json!({"id": c, "channelId": c}))
        .collect();
    let text = serde_json::json!({"op": "subscribe", "subscriptions": subs}).to_string();
    let mask = [0x12u8, 0x34, 0x56, 0x78];
    let mut frame = vec![0x81u8];
    assert!(text.len() < 65536);
    if text.len() < 126 {
        frame.push(0x80 | text.len() as u8);
    } else {
        frame.push(0x80 | 126);
        frame.extend_from_slice(&(text.len() as u16).to_be_bytes());
    }
    frame.extend_from_slice(&mask);
    frame.extend(text.bytes().enumerate().map(|(k, c)| c ^ mask[k % 4]));
    s.write_all(&frame).unwrap();
    s
}

struct Timing {
    lateness_p50: f64,
    lateness_p99: f64,
    lateness_p999: f64,
    step_p50: f64,
    step_p99: f64,
    ticks: u64,
}

fn timing(r: &BenchReport) -> Timing {
    let t = &r.plant.timing;
    Timing {
        lateness_p50: t.lateness_us.p50,
        lateness_p99: t.lateness_us.p99,
        lateness_p999: t.lateness_us.p999,
        step_p50: t.step_us.p50,
        step_p99: t.step_us.p99,
        ticks: t.ticks,
    }
}

#[test]
fn a_stalled_viewer_delays_no_tick() {
    let dir = std::env::temp_dir().join(format!("rollplant-live-stall-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mcap = dir.join("run.mcap");
    // The measurement of the README's figures is this test with more and longer rounds:
    // ROLLPLANT_STALL_ROUNDS=5 ROLLPLANT_STALL_DURATION=10 (default 2 rounds of 4 s).
    let env = |k: &str, d: u32| std::env::var(k).map_or(d, |v| v.parse().expect(k));
    let rounds = env("ROLLPLANT_STALL_ROUNDS", 2);
    let duration_s = env("ROLLPLANT_STALL_DURATION", 4);
    let duration = duration_s.to_string();
    let duration = duration.as_str();
    let mut clean = Vec::new();
    let mut stalled = Vec::new();
    let mut dropped = Vec::new();
    // Interleaved, in one sitting: clean, stalled, clean, stalled, ...; the best of each kind
    // is compared, so one noisy run of another session on the machine does not decide.
    for round in 0..rounds {
        let r = bench(
            &format!("live-clean-{}-{round}", std::process::id()),
            &["--duration", duration],
        );
        clean.push(timing(&r));

        let addr = format!("127.0.0.1:{}", free_port());
        let a = addr.clone();
        let viewer = std::thread::spawn(move || stalled_viewer(&a));
        let started = std::time::Instant::now();
        let r = bench(
            &format!("live-stall-{}-{round}", std::process::id()),
            &[
                "--duration",
                duration,
                "--foxglove",
                &addr,
                "--mcap",
                mcap.to_str().unwrap(),
            ],
        );
        let wall = started.elapsed().as_secs_f64();
        let held = viewer.join().unwrap();
        let fox = r.plant.live.foxglove.clone().expect("a foxglove summary");
        println!(
            "stalled run {round}: {wall:.2} s wall, foxglove {fox:?}, mcap {:?}",
            r.plant.live.mcap
        );
        assert_eq!(fox.clients, 1);
        assert!(fox.dropped > 0, "a viewer that never reads loses messages");
        assert_eq!(
            r.plant.live.mcap.as_ref().unwrap().dropped,
            0,
            "the recording lost nothing"
        );
        assert_eq!(r.plant.log_dropped, 0);
        // The run ends on time: its loop ran its ticks, and the server did not hold it up
        // (the bench's own set-up, the offline run, takes well under these 3 s).
        assert!(wall < f64::from(duration_s) + 3.0, "{wall} s");
        drop(held);
        dropped.push(fox.dropped);
        stalled.push(timing(&r));
    }
    let best = |v: &[Timing], f: fn(&Timing) -> f64| v.iter().map(f).fold(f64::INFINITY, f64::min);
    println!("                 lateness p50      p99    p99.9   step p50      p99 (us)   ticks");
    for (name, v) in [("without viewer", &clean), ("stalled viewer", &stalled)] {
        for t in v.iter() {
            println!(
                "{name}    {:>8.1} {:>8.1} {:>8.1} {:>10.1} {:>8.1}   {}",
                t.lateness_p50, t.lateness_p99, t.lateness_p999, t.step_p50, t.step_p99, t.ticks
            );
        }
    }
    let (c_late, s_late) = (
        best(&clean, |t| t.lateness_p99),
        best(&stalled, |t| t.lateness_p99),
    );
    let (c_step, s_step) = (best(&clean, |t| t.step_p99), best(&stalled, |t| t.step_p99));
    println!(
        "best p99 lateness {c_late:.1} vs {s_late:.1} us (ratio {:.2}); best p99 step {c_step:.1} \
         vs {s_step:.1} us (ratio {:.2}); dropped {dropped:?}",
        s_late / c_late,
        s_step / c_step
    );
    let median = |v: &[Timing], f: fn(&Timing) -> f64| {
        let mut x: Vec<f64> = v.iter().map(f).collect();
        x.sort_by(f64::total_cmp);
        x[x.len() / 2]
    };
    for (what, f) in [
        (
            "lateness p50",
            (|t: &Timing| t.lateness_p50) as fn(&Timing) -> f64,
        ),
        ("lateness p99", |t: &Timing| t.lateness_p99),
        ("lateness p99.9", |t: &Timing| t.lateness_p999),
        ("step p50", |t: &Timing| t.step_p50),
        ("step p99", |t: &Timing| t.step_p99),
    ] {
        let (c, s) = (median(&clean, f), median(&stalled, f));
        println!(
            "median {what}: {c:.1} us without, {s:.1} us with (ratio {:.2})",
            s / c
        );
    }
    // What a viewer could do to a tick is hold up the loop's hand-off to the server (it never
    // blocks: a bounded queue, dropped and counted when full): that shows as step time, the
    // loop's own work, judged here against the runs without a viewer, twice the clean run's p99
    // plus 100 us. Wake-up lateness is the machine's, not the viewer's: beside stress-ng a
    // FIFO-80 loop pinned to its CPU stalled for 20-30 ms (tests/live_mcap.rs's run in one
    // stress sitting), so its ratio between runs minutes apart is printed above, not judged.
    assert!(
        s_step <= 2.0 * c_step + 100.0,
        "step p99 {s_step} vs {c_step} us"
    );
    for s in &stalled {
        assert!(
            s.ticks >= u64::from(duration_s) * 1000,
            "the stalled run ran its {duration_s} s: {} ticks",
            s.ticks
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The shipped Foxglove layout: every panel of the layout tree is configured, and every topic
/// and field it plots or shows is one the plant publishes, by the schemas it advertises.
#[test]
fn the_layout_shows_what_the_plant_publishes() {
    let text =
        std::fs::read_to_string(common::repo().join("foxglove/rollplant-layout.json")).unwrap();
    let layout: Value = serde_json::from_str(&text).unwrap();
    let schemas: BTreeMap<&str, Value> = rollplant::live::messages::topics()
        .into_iter()
        .map(|t| (t.topic, serde_json::from_slice(&t.schema).unwrap()))
        .collect();
    fn leaves(node: &Value, out: &mut Vec<String>) {
        match node {
            Value::String(id) => out.push(id.clone()),
            Value::Object(o) => {
                assert!(["row", "column"].contains(&o["direction"].as_str().unwrap()));
                leaves(&o["first"], out);
                leaves(&o["second"], out);
            }
            other => panic!("not a layout node: {other}"),
        }
    }
    let mut ids = Vec::new();
    leaves(&layout["layout"], &mut ids);
    let config = layout["configById"].as_object().unwrap();
    assert_eq!(
        ids.len(),
        config.len(),
        "every configured panel is laid out"
    );
    let mut kinds = BTreeMap::new();
    for id in &ids {
        let c = &config[id.as_str()];
        let kind = id.split('!').next().unwrap();
        *kinds.entry(kind).or_insert(0) += 1;
        match kind {
            "Plot" => {
                for p in c["paths"].as_array().unwrap() {
                    let path = p["value"].as_str().unwrap();
                    let (topic, field) = path.split_once('.').unwrap();
                    let schema = schemas.get(topic).unwrap_or_else(|| panic!("{path}"));
                    assert!(schema["properties"][field].is_object(), "{path}");
                    assert_eq!(schema["properties"][field]["type"], "number", "{path}");
                }
            }
            "Table" => assert!(schemas.contains_key(c["topicPath"].as_str().unwrap())),
            "3D" => {
                assert_eq!(c["followTf"], "body");
                for topic in c["topics"].as_object().unwrap().keys() {
                    assert!(schemas.contains_key(topic.as_str()), "{topic}");
                }
            }
            other => panic!("unexpected panel {other}"),
        }
    }
    assert_eq!(
        kinds,
        BTreeMap::from([("3D", 1), ("Plot", 4), ("Table", 1)])
    );
    // The plots: roll, wheel loads, steering, bar torque.
    let plotted: Vec<&str> = ids
        .iter()
        .filter(|id| id.starts_with("Plot!"))
        .flat_map(|id| config[id.as_str()]["paths"].as_array().unwrap())
        .map(|p| p["value"].as_str().unwrap())
        .collect();
    for want in [
        "/vehicle/state.roll_deg",
        "/vehicle/wheels.load_fl_n",
        "/vehicle/wheels.load_rr_n",
        "/vehicle/inputs.road_wheel_angle_deg",
        "/vehicle/inputs.bar_torque_front_nm",
    ] {
        assert!(plotted.contains(&want), "{want} not plotted");
    }
    assert_eq!(config["Table!status"]["topicPath"], "/plant/status");
}
