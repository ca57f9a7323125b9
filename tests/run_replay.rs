//! `rollplant run` end to end on the in-process virtual bus, with an ECU thread steering it, then
//! a lockstep replay of the recorded candump log: the same inputs by tick give the same outputs.
//! And `rollplant replay` as a newcomer meets it: a run with other start settings replays with
//! no options from the sidecar its log has beside it, and without the sidecar it fails saying
//! the settings were not recorded and which options set them; an ECU's own recording is refused
//! as one; an edited log fails naming the line and the message that differ.

mod common;

use common::bus::Bus;
use rollplant::can::candump::Direction;
use rollplant::can::transport::{IdFilter, Transport, VirtualBus};
use rollplant::commands::run::{RunArgs, run};
use rollplant::config::plant_from;
use rollplant::plant::replay;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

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
    let args = common::args_of::<RunArgs>([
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
    ]);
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
    let mut plant = plant_from(Bus::new().profile, None, None, None, Some(75.0), None).unwrap();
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
    if let Some(&rollplant::plant::Mismatch { tick, .. }) = report.mismatches.first() {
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
    let mut other = plant_from(Bus::new().profile, None, None, None, Some(60.0), None).unwrap();
    assert!(replay(&mut other, &records).unwrap().mismatch_count > 0);
    std::fs::remove_dir_all(&dir).ok();
}

/// A run of `rollplant run` on its own virtual bus for `seconds`, recorded to `dir/run.log`
/// (and its sidecar), with `args` added; a thread sends `frames` on the bus, each after the
/// delay given with it.
fn record_run(
    dir: &std::path::Path,
    args: &[&str],
    seconds: &str,
    frames: Vec<(Duration, rollplant::can::Frame)>,
) -> std::path::PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let log = dir.join("run.log");
    let channel = format!("replay-{}-{}", std::process::id(), dir.display());
    let mut cli = vec![
        "run",
        "--interface",
        "virtual",
        "--channel",
        &channel,
        "--duration",
        seconds,
        "--candump",
        log.to_str().unwrap(),
        "--no-fifo",
        "--no-mlock",
        "--no-affinity",
        "--no-dma-latency",
    ];
    cli.extend(args);
    let run_args = common::args_of::<RunArgs>(cli);
    let sender_channel = channel.clone();
    let sender = std::thread::spawn(move || {
        let mut bus = VirtualBus::open(Some(&sender_channel), &IdFilter::all());
        for (after, frame) in frames {
            std::thread::sleep(after);
            bus.send(&frame).unwrap();
        }
    });
    let summary = run(&run_args, Arc::new(AtomicBool::new(false)), |_| {}).unwrap();
    sender.join().unwrap();
    println!("{}", summary.text());
    assert!(summary.timing.ticks > 100, "{}", summary.text());
    log
}

/// `rollplant replay` with `args`: (success, stdout, stderr).
fn replay_cli(args: &[&str]) -> (bool, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .arg("replay")
        .args(args)
        .output()
        .unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    );
    println!("replay {args:?}: {}\n{stdout}{stderr}", out.status);
    (out.status.success(), stdout, stderr)
}

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("rollplant-{name}-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    dir
}

/// FAULT_CTRL, page What, slot 0: RollAngle stuck at 7.5 deg (the README's `cansend can0
/// 110#000600000000F040`); [`from_now_on`] schedules it.
fn stuck_roll() -> rollplant::can::Frame {
    rollplant::can::Frame::classic(
        rollplant::plant::fault_ctrl::fault_ctrl_id(),
        &[0x00, 0x06, 0, 0, 0, 0, 0xF0, 0x40],
    )
    .unwrap()
}

/// FAULT_CTRL, page When, slot 0: from model time 0 until cleared (`110#0800000000000000`).
fn from_now_on() -> rollplant::can::Frame {
    rollplant::can::Frame::classic(
        rollplant::plant::fault_ctrl::fault_ctrl_id(),
        &[0x08, 0, 0, 0, 0, 0, 0, 0],
    )
    .unwrap()
}

/// A run at 75 km/h (the plant settings' 60) with the active bar that took a fault over the
/// bus.
fn record_non_default_run(dir: &std::path::Path) -> std::path::PathBuf {
    record_run(
        dir,
        &[
            "--speed-kmh",
            "75",
            "--bar",
            "active",
            "--allow-fault-injection",
        ],
        "0.4",
        vec![
            (Duration::from_millis(150), stuck_roll()),
            (Duration::from_millis(5), from_now_on()),
        ],
    )
}

#[test]
fn a_run_with_other_start_settings_replays_with_no_options_from_its_sidecar() {
    let dir = scratch("sidecar");
    let log = record_non_default_run(&dir);
    let sidecar = dir.join("run.log.replay.toml");
    let text = std::fs::read_to_string(&sidecar).expect("run --candump writes the sidecar");
    let settings: toml::Table = toml::from_str(&text).unwrap();
    assert_eq!(settings["speed_kmh"].as_float(), Some(75.0), "{text}");
    assert_eq!(settings["bar"].as_str(), Some("active"), "{text}");
    assert_eq!(settings["allow_fault_injection"].as_bool(), Some(true));
    assert_eq!(settings["bus_profile"].as_str(), Some("embedded default"));
    assert_eq!(settings["plant_config"].as_str(), Some("embedded default"));
    assert_eq!(settings["dt_s"].as_float(), Some(0.001));
    assert_eq!(
        settings["rollplant_version"].as_str(),
        Some(env!("CARGO_PKG_VERSION"))
    );
    // The log has the fault frame, so that the replay must take it to match.
    let records = rollplant::can::candump::read_log(std::io::BufReader::new(
        std::fs::File::open(&log).unwrap(),
    ))
    .unwrap();
    assert!(
        records
            .iter()
            .any(|r| r.frame == stuck_roll() && r.direction == Some(Direction::Received))
    );

    let (ok, stdout, stderr) = replay_cli(&["--log", log.to_str().unwrap()]);
    assert!(ok, "{stdout}{stderr}");
    assert!(stdout.contains(", 0 differ"), "{stdout}");
    assert!(
        stderr.contains("start settings from") && stderr.contains("75 km/h, bar active"),
        "{stderr}"
    );
    assert!(!stderr.contains("warning"), "{stderr}");

    // A setting given on the command line wins, with a warning naming both values.
    let (ok, _, stderr) = replay_cli(&["--log", log.to_str().unwrap(), "--speed-kmh", "60"]);
    assert!(!ok);
    assert!(
        stderr.contains("warning: --speed-kmh 60 given, the run started at 75 km/h"),
        "{stderr}"
    );
    assert!(
        stderr.contains("the command line overrode the run's start settings (--speed-kmh 60"),
        "{stderr}"
    );
    assert!(!stderr.contains("not recorded"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn without_its_sidecar_a_replay_fails_naming_the_settings_not_recorded() {
    let dir = scratch("no-sidecar");
    let log = record_non_default_run(&dir);
    std::fs::remove_file(dir.join("run.log.replay.toml")).unwrap();
    let (ok, stdout, stderr) = replay_cli(&["--log", log.to_str().unwrap()]);
    assert!(!ok, "{stdout}");
    for needle in [
        "the replay does not reproduce the recorded outputs of",
        "start settings were not recorded",
        "run.log.replay.toml",
        "--speed-kmh",
        "--bar",
        "--config",
        "--vehicle",
        "--bus",
        "--allow-fault-injection",
        "first difference: line ",
    ] {
        assert!(stderr.contains(needle), "no {needle:?} in {stderr}");
    }
    // The FAULT_CTRL frame refused is named first, as the likely cause.
    let cause = stderr
        .find("likely cause: the log has 2 FAULT_CTRL frames")
        .expect(&stderr);
    assert!(cause < stderr.find("not recorded").unwrap(), "{stderr}");
    // Only fault injection missing: the refused FAULT_CTRL frame is the cause it names.
    let (ok, _, stderr) = replay_cli(&[
        "--log",
        log.to_str().unwrap(),
        "--speed-kmh",
        "75",
        "--bar",
        "active",
    ]);
    assert!(!ok);
    assert!(
        stderr.contains("likely cause: the log has 2 FAULT_CTRL frames"),
        "{stderr}"
    );
    assert!(stderr.contains("RollAngle"), "{stderr}");
    // Given the settings, it replays.
    let (ok, stdout, stderr) = replay_cli(&[
        "--log",
        log.to_str().unwrap(),
        "--speed-kmh",
        "75",
        "--bar",
        "active",
        "--allow-fault-injection",
    ]);
    assert!(ok, "{stdout}{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_tampered_log_fails_naming_the_line_and_the_message() {
    let dir = scratch("tampered");
    let log = record_run(&dir, &[], "0.3", Vec::new());
    let profile = Bus::new().profile;
    let roll_id = profile
        .outputs()
        .iter()
        .find(|m| m.name() == "ROLL_STATE")
        .unwrap()
        .id();
    let text = std::fs::read_to_string(&log).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    // The 100th ROLL_STATE sent: its first data byte changed.
    let (k, line) = lines
        .iter()
        .enumerate()
        .filter(|(_, l)| {
            let r = rollplant::can::candump::parse_line(l).unwrap();
            r.direction == Some(Direction::Transmitted) && r.frame.can_id() == roll_id
        })
        .nth(100)
        .map(|(k, l)| (k, l.clone()))
        .unwrap();
    let hash = line.find('#').unwrap();
    let old = u8::from_str_radix(&line[hash + 1..hash + 3], 16).unwrap();
    let new = format!("{:02X}", old ^ 0x55);
    lines[k] = format!("{}{new}{}", &line[..hash + 1], &line[hash + 3..]);
    std::fs::write(&log, lines.join("\n") + "\n").unwrap();

    let (ok, _, stderr) = replay_cli(&["--log", log.to_str().unwrap()]);
    assert!(!ok);
    let line_no = k + 1;
    assert!(
        stderr.contains(": 1 of ") && stderr.contains(" output frames differ"),
        "{stderr}"
    );
    assert!(
        stderr.contains(&format!("first difference: line {line_no} of ")),
        "not line {line_no}: {stderr}"
    );
    assert!(
        stderr.contains(&format!("ROLL_STATE (0x{roll_id}) recorded {new} ")),
        "{stderr}"
    );
    assert!(stderr.contains("signals that differ: "), "{stderr}");
    assert!(!stderr.contains("not recorded"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_ecu_side_recording_is_refused_as_one() {
    let dir = scratch("ecu-side");
    std::fs::create_dir_all(&dir).unwrap();
    let (ecu_log, plant_log) = (dir.join("ecu.log"), dir.join("plant.log"));
    let channel = format!("replay-ecu-{}", std::process::id());
    let args = common::args_of::<rollplant::commands::bench::BenchArgs>([
        "bench",
        "--interface",
        "virtual",
        "--channel",
        &channel,
        "--duration",
        "0.3",
        "--record",
        ecu_log.to_str().unwrap(),
        "--plant-candump",
        plant_log.to_str().unwrap(),
        "--no-fifo",
        "--no-mlock",
        "--no-affinity",
        "--no-dma-latency",
    ]);
    rollplant::commands::bench::run_bench(&args, Arc::new(AtomicBool::new(false)), |_| {}).unwrap();
    assert!(
        dir.join("plant.log.replay.toml").exists(),
        "bench writes the plant's sidecar"
    );
    assert!(!dir.join("ecu.log.replay.toml").exists());

    let (ok, _, stderr) = replay_cli(&["--log", ecu_log.to_str().unwrap()]);
    assert!(!ok);
    for needle in [
        "cannot replay",
        "ecu.log",
        "this is an ECU-side recording",
        "ROLL_STATE",
        "STEER_CMD",
        "`rollplant run --candump FILE`",
        "`rollplant bench --plant-candump FILE`",
    ] {
        assert!(stderr.contains(needle), "no {needle:?} in {stderr}");
    }
    // The plant's log of the same run is no ECU's.
    let (_, _, stderr) = replay_cli(&["--log", plant_log.to_str().unwrap()]);
    assert!(!stderr.contains("ECU-side"), "{stderr}");
    assert!(stderr.contains("start settings from"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}
