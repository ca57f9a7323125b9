//! MCAP recordings read back with the `mcap` crate's reader:
//! - a `bench` run on the virtual bus with `--mcap`, `--plant-csv` and `--plant-candump`: every
//!   topic with its JSON schema, `/vehicle/state` one message per sample at `--foxglove-rate` for
//!   every tick of the run, `/can/frames` the candump log's frames one for one (ID, data,
//!   direction, time), roll equal to the CSV's;
//! - `simulate`'s offline recording against the offline CSV writer;
//! - on a one-sided bump, the road under each wheel in `/vehicle/wheels` and the road ribbon
//!   and the wheels on it in `/vehicle/scene` (none on the flat road).

mod common;

use rollplant::can::candump::{Direction, read_log};
use rollplant::commands::bench::{BenchArgs, run_bench};
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

const TOPICS: [&str; 7] = [
    "/vehicle/state",
    "/vehicle/wheels",
    "/vehicle/inputs",
    "/plant/status",
    "/can/frames",
    "/vehicle/scene",
    "/tf",
];

/// The messages of each topic (log time, JSON), after checking each channel's schema.
fn read_mcap(path: &std::path::Path) -> BTreeMap<String, Vec<(u64, Value)>> {
    let bytes = std::fs::read(path).unwrap();
    let mut topics: BTreeMap<String, Vec<(u64, Value)>> = BTreeMap::new();
    let mut schemas: BTreeMap<String, Value> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        assert_eq!(m.channel.message_encoding, "json");
        let schema = m
            .channel
            .schema
            .as_ref()
            .expect("every channel has a schema");
        assert_eq!(schema.encoding, "jsonschema");
        let schema: Value = serde_json::from_slice(&schema.data).unwrap();
        let value: Value = serde_json::from_slice(&m.data).unwrap();
        // Every field of the message is a property of its schema, and every required one is there.
        let props = schema["properties"].as_object().expect("schema properties");
        let obj = value.as_object().expect("a JSON object");
        for key in obj.keys() {
            assert!(
                props.contains_key(key),
                "{}: {key} not in the schema",
                m.channel.topic
            );
        }
        for req in schema["required"].as_array().into_iter().flatten() {
            assert!(
                obj.contains_key(req.as_str().unwrap()),
                "{}: {req} missing",
                m.channel.topic
            );
        }
        schemas.insert(m.channel.topic.clone(), schema);
        topics
            .entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, value));
    }
    // The summary section names the same channels, each with its schema.
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let names: BTreeSet<_> = summary.channels.values().map(|c| c.topic.clone()).collect();
    assert_eq!(names, TOPICS.iter().map(|t| t.to_string()).collect());
    assert!(summary.channels.values().all(|c| c.schema.is_some()));
    // The 3D scene's topics carry Foxglove's well-known schema names, so its 3D panel draws them.
    for c in summary.channels.values() {
        let want = match c.topic.as_str() {
            "/vehicle/scene" => "foxglove.SceneUpdate",
            "/tf" => "foxglove.FrameTransform",
            _ => continue,
        };
        assert_eq!(c.schema.as_ref().unwrap().name, want);
    }
    topics
}

/// `/tf` is world -> body with the state's roll, pitch and yaw at the same log time; the scene
/// has the body box, four wheels with load arrows and, every 0.5 s, the trajectory.
fn check_scene(topics: &BTreeMap<String, Vec<(u64, Value)>>) {
    let state = &topics["/vehicle/state"];
    for ((t0, s), ((t1, tf), (t2, scene))) in state
        .iter()
        .zip(topics["/tf"].iter().zip(&topics["/vehicle/scene"]))
    {
        assert_eq!((t0, t0), (t1, t2));
        assert_eq!(tf["parent_frame_id"], "world");
        assert_eq!(tf["child_frame_id"], "body");
        let q = |k: &str| tf["rotation"][k].as_f64().unwrap();
        let (w, x, y, z) = (q("w"), q("x"), q("y"), q("z"));
        let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
        let pitch = -(2.0 * (w * y - z * x)).asin();
        let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
        for (got, key) in [(roll, "roll_deg"), (pitch, "pitch_deg"), (yaw, "yaw_deg")] {
            let want = s[key].as_f64().unwrap();
            assert!(
                (got.to_degrees() - want).abs() < 1e-6,
                "{key}: {got} vs {want}"
            );
        }
        assert_eq!(tf["translation"]["x"], s["x_m"]);
        let entities = scene["entities"].as_array().unwrap();
        let wheels = entities.iter().find(|e| e["id"] == "wheels").unwrap();
        assert_eq!(wheels["cylinders"].as_array().unwrap().len(), 4);
        assert_eq!(wheels["arrows"].as_array().unwrap().len(), 4);
        assert!(entities.iter().any(|e| e["id"] == "body"));
        assert!(
            entities.iter().all(|e| e["id"] != "road"),
            "a flat, dry road draws no ribbon"
        );
    }
    let tracks = topics["/vehicle/scene"]
        .iter()
        .filter(|(_, m)| {
            m["entities"]
                .as_array()
                .unwrap()
                .iter()
                .any(|e| e["id"] == "trajectory")
        })
        .count();
    let span_s = state.last().unwrap().1["time_s"].as_f64().unwrap();
    assert!(
        (tracks as f64 - span_s / 0.5).abs() <= 1.5,
        "{tracks} trajectories in {span_s} s: one every 0.5 s"
    );
}

fn csv_rows(path: &std::path::Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect()
}

#[test]
fn bench_recording_holds_every_sample_and_frame() {
    let dir = std::env::temp_dir().join(format!("rollplant-live-mcap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (mcap, csv, log) = (
        dir.join("run.mcap"),
        dir.join("run.csv"),
        dir.join("run.log"),
    );
    let channel = format!("live-mcap-{}", std::process::id());
    let args = common::args_of::<BenchArgs>([
        "bench",
        "--interface",
        "virtual",
        "--channel",
        &channel,
        "--duration",
        "2",
        "--foxglove-rate",
        "250",
        "--mcap",
        mcap.to_str().unwrap(),
        "--plant-csv",
        csv.to_str().unwrap(),
        "--plant-candump",
        log.to_str().unwrap(),
    ]);
    let report = run_bench(&args, Arc::new(AtomicBool::new(false)), |s| {
        eprintln!("{s}")
    })
    .unwrap();
    println!("{}", report.text());
    assert_eq!(
        report.plant.log_dropped, 0,
        "the logging thread fell behind"
    );
    let live = report.plant.live.mcap.as_ref().expect("an MCAP summary");
    assert_eq!(live.dropped, 0, "the MCAP recorder fell behind");
    assert_eq!(live.errors, 0);

    let topics = read_mcap(&mcap);
    for t in TOPICS {
        assert!(topics.contains_key(t), "{t} missing");
    }
    let ticks = report.plant.timing.ticks;
    let state = &topics["/vehicle/state"];
    // One sample every 4 ticks (250 Hz at 1 kHz), from tick 0 to the last, none missing.
    assert_eq!(state.len() as u64, ticks.div_ceil(4), "{ticks} ticks");
    for (k, (_, m)) in state.iter().enumerate() {
        assert_eq!(m["tick"].as_u64(), Some(4 * k as u64));
    }
    for t in [
        "/vehicle/wheels",
        "/vehicle/inputs",
        "/plant/status",
        "/vehicle/scene",
        "/tf",
    ] {
        assert_eq!(topics[t].len(), state.len(), "{t}");
    }
    check_scene(&topics);

    // Roll equal to the CSV's (one row per tick) at the CSV's precision; time likewise.
    let rows = csv_rows(&csv);
    assert_eq!(rows.len() as u64, ticks);
    let mut moving = 0;
    for (_, m) in state {
        let row = &rows[m["tick"].as_u64().unwrap() as usize];
        assert_eq!(format!("{:.4}", m["time_s"].as_f64().unwrap()), row[0]);
        assert_eq!(format!("{:.5}", m["roll_deg"].as_f64().unwrap()), row[2]);
        moving += usize::from(m["roll_deg"].as_f64().unwrap().abs() > 1.0);
    }
    assert!(moving > 0, "the run rolled");

    // Every frame of the candump log, in order, with its direction and time.
    let records = read_log(std::io::BufReader::new(std::fs::File::open(&log).unwrap())).unwrap();
    let frames = &topics["/can/frames"];
    assert_eq!(frames.len(), records.len());
    assert!(records.len() as u64 > ticks, "frames both ways every tick");
    let mut decoded = 0;
    for ((time, m), r) in frames.iter().zip(&records) {
        assert_eq!(m["id"].as_u64(), Some(u64::from(r.frame.id())));
        assert_eq!(m["extended"].as_bool(), Some(r.frame.is_extended()));
        assert_eq!(m["fd"].as_bool(), Some(r.frame.is_fd()));
        let hex: String = r.frame.data().iter().map(|b| format!("{b:02X}")).collect();
        assert_eq!(m["data"].as_str(), Some(hex.as_str()));
        let dir = match r.direction {
            Some(Direction::Received) => "rx",
            Some(Direction::Transmitted) => "tx",
            None => panic!("the plant's log has directions"),
        };
        assert_eq!(m["direction"].as_str(), Some(dir));
        assert_eq!(
            time / 1000,
            r.timestamp_ns / 1000,
            "same clock as the candump log"
        );
        if r.frame.id() == 0x200 {
            // ROLL_STATE decoded by the profile's DBC.
            assert_eq!(m["message"].as_str(), Some("ROLL_STATE"));
            assert!(m["signals"]["RollAngle"].is_f64());
            decoded += 1;
        }
    }
    assert!(decoded > 0);
    // The ECU runs the plant; /plant/status counts the plant's rejections as its summary
    // does, and each is one a stall of the ECU's loop, measured in the run, explains.
    let status = &topics["/plant/status"];
    assert!(status.iter().any(|(_, m)| m["mode"] == "running"));
    let rejected: u64 = report.plant.rejected.iter().map(|(_, n)| n).sum();
    let last = status.last().unwrap().1["rejected"]["total"].as_u64();
    assert!(
        last <= Some(rejected),
        "/plant/status counts {last:?} rejections, the summary {rejected}"
    );
    common::explain::assert_bench_consequences_explained(&report);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn simulate_recording_matches_its_csv() {
    use rollplant::maneuver::SteeringRule;
    use rollplant::model::{BarMode, Inputs, Vehicle, VehicleParams};
    use rollplant::sim::{SimSettings, simulate};
    let dir = std::env::temp_dir().join(format!("rollplant-live-sim-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("sim.mcap");
    let vehicle = Vehicle::new(VehicleParams::paper());
    let settings = SimSettings {
        speed: 75.0 / 3.6,
        bar_mode: BarMode::Passive,
        hold_speed: true,
        dt: 1e-3,
        duration: 3.0,
    };
    let rule = SteeringRule::load("paper-fig5").unwrap();
    let (samples, _) = simulate(&vehicle, &rule, &settings).unwrap();
    let profile = Arc::new(rollplant::bus::BusProfile::embedded().unwrap());
    let frames = rollplant::plant::offline_frames(&vehicle, &profile, &samples, settings.dt);
    let counts = rollplant::live::write_offline_mcap(
        &path,
        &profile,
        (100.0, settings.dt),
        vehicle.params(),
        &samples,
        Inputs::new(settings.bar_mode, settings.speed),
        &frames,
    )
    .unwrap();
    let topics = read_mcap(&path);
    let state = &topics["/vehicle/state"];
    // 3001 samples (0 to 3 s) at 100 Hz: steps 0, 10, ..., 3000.
    assert_eq!(state.len(), 301);
    assert_eq!(topics["/can/frames"].len(), frames.len());
    assert_eq!(counts.written as usize, 6 * 301 + frames.len());
    let mut csv = Vec::new();
    rollplant::report::write_csv(&mut csv, &samples).unwrap();
    let rows: Vec<Vec<String>> = String::from_utf8(csv)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect();
    for (k, (time, m)) in state.iter().enumerate() {
        assert_eq!(*time, 10_000_000 * k as u64, "log time is model time");
        let row = &rows[10 * k];
        assert_eq!(format!("{:.5}", m["roll_deg"].as_f64().unwrap()), row[2]);
        assert_eq!(
            m["roll_deg"].as_f64().unwrap(),
            samples[10 * k].out.roll.to_degrees()
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// 30 m of flat road, then a 5 cm bump under the left wheels (`hil-config/roads/bump-left.toml`)
/// at 36 km/h: `/vehicle/wheels` carries each wheel's road height and friction as the samples
/// have them, the wheels stand on the road, and the ribbon under the front wheels rises to the
/// bump on the left track only, coloured as the tire data's own surface (mu 1).
#[test]
fn the_road_under_the_wheels_is_recorded_and_drawn() {
    use rollplant::maneuver::SteeringRule;
    use rollplant::model::{BarMode, Inputs, Vehicle, VehicleParams};
    use rollplant::sim::{SimSettings, simulate};
    let dir = std::env::temp_dir().join(format!("rollplant-live-road-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bump.mcap");
    let road = rollplant::config::load_road(&format!(
        "{}/hil-config/roads/bump-left.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
    .table;
    let vehicle = Vehicle::new(VehicleParams::paper()).with_road(road);
    let settings = SimSettings {
        speed: 10.0,
        bar_mode: BarMode::Passive,
        hold_speed: true,
        dt: 1e-3,
        duration: 5.0,
    };
    let rule = SteeringRule::load("straight").unwrap();
    let (samples, _) = simulate(&vehicle, &rule, &settings).unwrap();
    let profile = Arc::new(rollplant::bus::BusProfile::embedded().unwrap());
    rollplant::live::write_offline_mcap(
        &path,
        &profile,
        (100.0, settings.dt),
        vehicle.params(),
        &samples,
        Inputs::new(settings.bar_mode, settings.speed),
        &[],
    )
    .unwrap();
    let topics = read_mcap(&path);
    let keys = ["road_fl_m", "road_fr_m", "road_rl_m", "road_rr_m"];
    let mus = ["mu_fl", "mu_fr", "mu_rl", "mu_rr"];
    let mut highest = [0.0f64; 4];
    for (k, (_, w)) in topics["/vehicle/wheels"].iter().enumerate() {
        let out = &samples[10 * k].out;
        for j in 0..4 {
            assert_eq!(w[keys[j]].as_f64().unwrap(), out.road_height[j]);
            assert_eq!(w[mus[j]].as_f64().unwrap(), out.road_mu[j]);
            highest[j] = highest[j].max(out.road_height[j]);
        }
    }
    // At 10 m/s and 100 samples/s the 0.6 m bump is sampled at least once under each left wheel.
    assert!(highest[0] > 0.02 && highest[2] > 0.02, "{highest:?}");
    assert_eq!((highest[1], highest[3]), (0.0, 0.0));
    let (mut ribbons, mut top) = (0, [0.0f64; 2]);
    for ((_, w), (_, scene)) in topics["/vehicle/wheels"]
        .iter()
        .zip(&topics["/vehicle/scene"])
    {
        let entities = scene["entities"].as_array().unwrap();
        let wheels = entities.iter().find(|e| e["id"] == "wheels").unwrap();
        for (j, c) in wheels["cylinders"].as_array().unwrap().iter().enumerate() {
            let z = c["pose"]["position"]["z"].as_f64().unwrap();
            let base = wheels["arrows"][j]["pose"]["position"]["z"]
                .as_f64()
                .unwrap();
            assert_eq!(
                base,
                w[keys[j]].as_f64().unwrap(),
                "the load arrow starts on the road"
            );
            assert!(
                (z - base - 0.32).abs() < 1e-12,
                "the wheel stands on the road"
            );
        }
        if let Some(road) = entities.iter().find(|e| e["id"] == "road") {
            ribbons += 1;
            let lines = road["lines"].as_array().unwrap();
            assert_eq!(lines.len(), 2, "a band per track");
            for (k, line) in lines.iter().enumerate() {
                let points = line["points"].as_array().unwrap();
                assert!(points.len() <= 600);
                assert_eq!(line["colors"].as_array().unwrap().len(), points.len());
                for p in points {
                    top[k] = top[k].max(p["z"].as_f64().unwrap());
                }
                for c in line["colors"].as_array().unwrap() {
                    assert_eq!(c["r"], 0.45, "mu 1 all along");
                }
            }
        }
    }
    // 50 m driven: re-sent every 2.5 m from where the road is first seen not to be flat (30 m).
    assert!((6..=9).contains(&ribbons), "{ribbons} ribbons");
    // A point every 0.1 m: the nearest one is at most 5 cm from the top of the 0.6 m cosine
    // bump, where its height is 0.05 (1 + cos(2 pi 0.05 / 0.6)) / 2.
    let bound = 0.05 * (1.0 + (2.0 * std::f64::consts::PI * 0.05 / 0.6).cos()) / 2.0;
    assert!(
        top[0] >= bound - 1e-9 && top[1] == 0.0,
        "ribbon tops {top:?}, bound {bound}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_rates_are_refused() {
    for (rate, want) in [
        (300.0, "does not divide"),
        (0.0, "positive"),
        (2000.0, "at most"),
    ] {
        let e = rollplant::live::decimation(rate, 1e-3)
            .unwrap_err()
            .to_string();
        assert!(e.contains(want), "{rate}: {e}");
    }
    assert_eq!(rollplant::live::decimation(1000.0, 1e-3).unwrap(), 1);
    assert_eq!(rollplant::live::decimation(100.0, 1e-3).unwrap(), 10);
}

#[test]
fn ctrl_c_finalises_the_recording() {
    let dir = std::env::temp_dir().join(format!("rollplant-live-int-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mcap = dir.join("run.mcap");
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .args(["run", "--interface", "virtual", "--channel"])
        .arg(format!("live-int-{}", std::process::id()))
        .arg("--mcap")
        .arg(&mcap)
        .arg("--json")
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the plant has run a while: the file grows past its header once chunks are written.
    let started = std::time::Instant::now();
    while std::fs::metadata(&mcap).map_or(0, |m| m.len()) < 20_000 {
        assert!(started.elapsed().as_secs() < 60, "the recording never grew");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    // SAFETY: kill(2) on our own child's pid.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGINT) }, 0);
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "exit status {:?}", out.status);
    let summary: Value = serde_json::from_slice(&out.stdout).unwrap();
    let ticks = summary["ticks"].as_u64().unwrap();
    let topics = read_mcap(&mcap);
    // Every sample up to the last tick is in the finalised file (nothing was dropped).
    assert_eq!(summary["live"]["mcap"]["dropped"].as_u64(), Some(0));
    assert_eq!(topics["/vehicle/state"].len() as u64, ticks.div_ceil(10));
    std::fs::remove_dir_all(&dir).unwrap();
}
