//! `rollplant run` end to end on the in-process virtual bus, with an ECU thread steering it, then
//! a lockstep replay of the recorded candump log: the same inputs by tick give the same outputs.

mod common;

use clap::Parser;
use common::bus::Bus;
use rollplant::can::transport::{IdFilter, Transport, VirtualBus};
use rollplant::commands::run::{RunArgs, run};
use rollplant::plant::{plant_from, replay};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    run: RunArgs,
}

#[test]
fn a_real_time_run_is_reproduced_by_its_lockstep_replay() {
    let dir = std::env::temp_dir().join(format!("rollplant-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let log = dir.join("run.log");
    let channel = format!("replay-test-{}", std::process::id());
    let args = Cli::parse_from([
        "run",
        "--interface",
        "virtual",
        "--channel",
        &channel,
        "--duration",
        "1.5",
        "--speed-kmh",
        "75",
        "--candump",
        log.to_str().unwrap(),
        // No real-time set-up: tests share the machine and may run unprivileged.
        "--no-fifo",
        "--no-mlock",
        "--no-affinity",
        "--no-dma-latency",
    ])
    .run;
    let done = Arc::new(AtomicBool::new(false));
    let ecu_done = Arc::clone(&done);
    let ecu_channel = channel.clone();
    let ecu = std::thread::spawn(move || {
        let mut bus = VirtualBus::open(Some(&ecu_channel), &IdFilter::all());
        let codec = Bus::new();
        let rule = rollplant::maneuver::named("paper-fig5").unwrap();
        let (start, mut counter, mut rolls) = (Instant::now(), 0u64, 0u64);
        while !ecu_done.load(Ordering::Acquire) {
            counter += 1;
            let t = start.elapsed().as_secs_f64();
            let _ = bus.send(&codec.steer(rule.angle_at(t).to_degrees(), counter));
            while let Ok(Some(r)) = bus.recv() {
                if let rollplant::can::transport::Event::Frame(f) = r.event {
                    rolls += u64::from(codec.roll(&f).is_some());
                }
            }
            std::thread::sleep(Duration::from_micros(900));
        }
        rolls
    });
    let summary = run(&args, Arc::new(AtomicBool::new(false)), |_| {}).unwrap();
    done.store(true, Ordering::Release);
    let rolls = ecu.join().unwrap();
    assert!(summary.timing.ticks > 500, "{}", summary.text());
    assert!(rolls > 500, "the ECU saw {rolls} ROLL_STATE frames");
    let steer_in = summary.frames_in[0].1;
    assert!(steer_in > 500, "{}", summary.text());
    // `run --json`: every figure of the summary, by name.
    let json = serde_json::to_value(&summary).unwrap();
    for key in [
        "ticks",
        "overruns",
        "caught_up_steps",
        "skipped_releases",
        "reanchors",
        "max_model_lag_s",
        "model_time_s",
        "wall_time_s",
        "frames_in",
        "frames_out",
        "rejected",
        "faults_seen",
    ] {
        assert!(json.get(key).is_some(), "no `{key}` in {json}");
    }
    for key in [
        "malformed",
        "ignored",
        "queue_full_drops",
        "frames_in",
        "frames_out",
    ] {
        assert!(
            json["transport"].get(key).is_some(),
            "no transport.{key} in {json}"
        );
    }
    assert!(json["bus_errors"].get("send").is_some(), "{json}");
    assert_eq!(json["ticks"], summary.timing.ticks);
    assert_eq!(json["frames_in"][0][0], "STEER_CMD");
    assert_eq!(json["frames_in"][0][1], steer_in);
    let (model, wall) = (summary.timing.model_time_s, summary.timing.wall_time_s);
    assert!(
        model > 0.0 && model <= wall + 1e-9,
        "model time {model} s, wall time {wall} s"
    );
    assert!(summary.timing.max_model_lag_s >= wall - model - 1e-12);
    if summary.timing.reanchors == 0 {
        // Never beyond the catch-up bound: the lag is at most the bound (50 ms) plus a period.
        assert!(
            summary.timing.max_model_lag_s <= 0.051,
            "model time {} s behind wall time",
            summary.timing.max_model_lag_s
        );
    }

    let records = rollplant::can::candump::read_log(std::io::BufReader::new(
        std::fs::File::open(&log).unwrap(),
    ))
    .unwrap();
    let mut plant = plant_from(Bus::new().profile, None, None, Some(75.0), None).unwrap();
    let report = replay(&mut plant, &records).unwrap();
    assert_eq!(report.ticks, summary.timing.ticks);
    assert!(report.inputs >= steer_in);
    assert_eq!(report.mismatch_count, 0, "{:?}", report.mismatches);
    assert!(plant.state().roll > 0.0, "the replayed car turned");

    // A replay with other settings does not match: the check can fail.
    let mut other = plant_from(Bus::new().profile, None, None, Some(60.0), None).unwrap();
    assert!(replay(&mut other, &records).unwrap().mismatch_count > 0);
    std::fs::remove_dir_all(&dir).ok();
}
