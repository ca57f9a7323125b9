//! `rollplant run` end to end on the in-process virtual bus, with an ECU thread steering it, then
//! a lockstep replay of the recorded candump log: the same inputs by tick give the same outputs.

mod common;

use clap::Parser;
use common::bus::Bus;
use rollplant::can::candump::Direction;
use rollplant::can::transport::{IdFilter, Transport, VirtualBus};
use rollplant::commands::run::{RunArgs, run};
use rollplant::config::plant_from;
use rollplant::plant::replay;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    run: RunArgs,
}

const MS: u64 = 1_000_000;

/// `CLOCK_REALTIME` now, ns: the clock of a candump log's times.
fn realtime_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

/// The time of each publishing tick of a log, in order: its sent frames' common time (as replay
/// groups them). On this profile ROLL_STATE goes out every tick, so these are all the ticks.
fn tick_times(records: &[rollplant::can::candump::CandumpLine]) -> Vec<u64> {
    let mut times: Vec<u64> = records
        .iter()
        .filter(|r| r.direction == Some(Direction::Transmitted))
        .map(|r| r.timestamp_ns)
        .collect();
    times.dedup();
    times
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
        let mut sent = Vec::with_capacity(4000);
        while !ecu_done.load(Ordering::Acquire) {
            counter += 1;
            let t = start.elapsed().as_secs_f64();
            let frame = codec.steer(rule.angle_at(t).to_degrees(), counter);
            sent.push((realtime_ns(), frame));
            let _ = bus.send(&frame);
            while let Ok(Some(r)) = bus.recv() {
                if let rollplant::can::transport::Event::Frame(f) = r.event {
                    rolls += u64::from(codec.roll(&f).is_some());
                }
            }
            std::thread::sleep(Duration::from_micros(900));
        }
        (rolls, sent)
    });
    let summary = run(&args, Arc::new(AtomicBool::new(false)), |_| {}).unwrap();
    done.store(true, Ordering::Release);
    let (rolls, sent) = ecu.join().unwrap();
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
    // The replay judges each frame at the time of the step that read it (the log keeps no
    // arrival times), the run at its arrival time. Their counter verdicts differ where a
    // frame's gap to the one before is longer than 15 periods (the 4-bit counter's wrap bound,
    // bus::supervision) on one clock and not on the other: a sender pause within a step of the
    // bound, frames queued across a sender pause and read in one step (at start, after a plant
    // stall), a re-anchored plant reading frames sent 1 ms apart at steps far apart. The ECU
    // thread timed its sends: a mismatch must come at or after such a frame. The same for the
    // rate verdict, a generic cell-rate algorithm (bus::supervision) run here on both clocks:
    // frames queued and read in one step come at once on the replay's.
    let steer_id = Bus::new().steer(0.0, 0).can_id();
    let bound = 15 * MS;
    let rx = rollplant::bus::supervision::RxConfig::default();
    let emission = MS / u64::from(rx.flood_rate_factor); // STEER_CMD: every 1 ms (the DBC)
    let tolerance = emission * u64::from(rx.flood_burst);
    let conforms = |tat: &mut u64, now: u64| {
        let t = (*tat).max(now);
        let ok = t - now <= tolerance;
        if ok {
            *tat = t + emission;
        }
        ok
    };
    let (mut tat_sent, mut tat_read) = (0, 0);
    let mut sends = sent.iter();
    let mut previous: Option<(u64, u64)> = None;
    let mut unequal: Vec<(u64, String)> = Vec::new();
    for r in records
        .iter()
        .filter(|r| r.direction == Some(Direction::Received) && r.frame.can_id() == steer_id)
    {
        let &(sent_ns, _) = sends
            .find(|(_, f)| *f == r.frame)
            .expect("every logged STEER_CMD was sent by the ECU thread, in order");
        if conforms(&mut tat_sent, sent_ns) != conforms(&mut tat_read, r.timestamp_ns) {
            unequal.push((
                r.timestamp_ns,
                "a flood on one clock, not on the other".into(),
            ));
        }
        if let Some((sent_before, read_before)) = previous {
            let (sent_gap, read_gap) = (sent_ns - sent_before, r.timestamp_ns - read_before);
            if (sent_gap > bound) != (read_gap > bound) {
                unequal.push((
                    r.timestamp_ns,
                    format!(
                        "sent {} us, read {} us after the one before",
                        sent_gap / 1000,
                        read_gap / 1000
                    ),
                ));
            }
        }
        previous = Some((sent_ns, r.timestamp_ns));
    }
    println!(
        "STEER_CMD frames the replay may judge otherwise: {}",
        unequal.len()
    );
    for (at, why) in unequal.iter().take(5) {
        println!("    at {:.3} s: {why}", *at as f64 * 1e-9);
    }
    if let Some(&(tick, _, _)) = report.mismatches.first() {
        let times = tick_times(&records);
        assert_eq!(times.len() as u64, report.ticks, "every tick published");
        let tick_ns = times[tick as usize];
        assert!(
            unequal.iter().any(|&(at, _)| at <= tick_ns),
            "{} outputs differ from tick {tick} on, yet no STEER_CMD up to it had a gap to the one \
             before longer than 15 periods, or was a flood, when sent and not when read, or the \
             other way: {:?}",
            report.mismatch_count,
            report.mismatches
        );
        println!(
            "{} outputs differ from tick {tick} on, after such a frame",
            report.mismatch_count
        );
    }
    assert!(plant.state().roll > 0.0, "the replayed car turned");

    // A replay with other settings does not match: the check can fail.
    let mut other = plant_from(Bus::new().profile, None, None, Some(60.0), None).unwrap();
    assert!(replay(&mut other, &records).unwrap().mismatch_count > 0);
    std::fs::remove_dir_all(&dir).ok();
}
