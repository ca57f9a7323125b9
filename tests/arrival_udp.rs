//! `rollplant run --interface udp_multicast` against a 1 kHz python-can ECU
//! (tests/python/steer_1khz.py), in its own network namespace (common/netns.rs):
//!
//! - a stall: the plant is stopped with SIGSTOP for 100 ms and continued. Judged by arrival
//!   time, the backlog is no Flood, no CounterJump, no CommandTimeout; the plant catches up:
//!   every release of the grid runs, none is skipped (its lag at the end is printed).
//! - a junk flood: thousands of malformed datagrams per second (bursts of 200) beside the ECU:
//!   every STEER_CMD the ECU sent is read and accepted, none blamed as a CounterJump.
//!
//! Python is not a real-time sender: the ECU reports its own send gaps, and the plant's
//! verdicts are checked against them (a gap of more than 15 periods with a continuous counter
//! *is* a CounterJump, more than 50 ms a CommandTimeout), never by widening the bounds.

mod common;

use std::process::{Command, Stdio};
use std::time::Duration;

use common::netns;
use serde_json::Value;

const GROUP: &str = "239.74.163.2";

/// The shipped plant settings with a catch-up bound of 250 ms (shipped: 50 ms, which a 100 ms
/// stall exceeds by design: it would re-anchor and model time would lag for good).
fn plant_config() -> std::path::PathBuf {
    let text = std::fs::read_to_string(common::repo().join("hil-config/plant.toml")).unwrap();
    assert!(text.contains("max_catch_up_s = 0.05"));
    let text = text.replace("max_catch_up_s = 0.05", "max_catch_up_s = 0.25");
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("arrival-udp");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("plant.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn start_plant() -> std::process::Child {
    let child = Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .args(["run", "--interface", "udp_multicast", "--channel", GROUP])
        .arg("--config")
        .arg(plant_config())
        .arg("--json")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start rollplant run");
    // Open, joined and ticking before the ECU's first frame.
    std::thread::sleep(Duration::from_millis(700));
    child
}

fn python_script(args: &[&str]) -> Command {
    let mut c = Command::new(common::python());
    c.arg(common::repo().join("tests/python/steer_1khz.py"))
        .args(["--channel", GROUP])
        .arg("--dbc")
        .arg(common::dbc_path())
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

fn json_of(out: &std::process::Output, what: &str) -> Value {
    assert!(
        out.status.success(),
        "{what}: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "{what}: no JSON ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

fn pair(v: &Value, key: &str, name: &str) -> u64 {
    v[key]
        .as_array()
        .unwrap()
        .iter()
        .find(|kv| kv[0] == name)
        .unwrap_or_else(|| panic!("{key} has no {name}: {}", v[key]))[1]
        .as_u64()
        .unwrap()
}

fn count(ecu: &Value, key: &str) -> u64 {
    ecu[key]["count"].as_u64().unwrap()
}

/// What both tests check: every frame the ECU sent was read (accepted, held to resynchronise,
/// or rejected) or counted as the kernel's drop, and returns (accepted, rejected total).
fn accounted(plant: &Value, ecu: &Value) -> (u64, u64) {
    let sent = ecu["sent"].as_u64().unwrap();
    let accepted = pair(plant, "frames_in", "STEER_CMD");
    let rejected: u64 = plant["rejected"]
        .as_array()
        .unwrap()
        .iter()
        .map(|kv| kv[1].as_u64().unwrap())
        .sum();
    let held = plant["synchronising"].as_u64().unwrap();
    let drops = plant["rx_drops"].as_u64().unwrap();
    assert_eq!(
        accepted + held + rejected + drops,
        sent,
        "every STEER_CMD sent is read or counted as a drop (accepted {accepted}, held {held}, \
         rejected {rejected}, kernel drops {drops})"
    );
    (accepted, rejected)
}

#[test]
fn a_100_ms_sigstop_of_the_plant_is_caught_up_and_blamed_on_no_one() {
    if !netns::enter("a_100_ms_sigstop_of_the_plant_is_caught_up_and_blamed_on_no_one") {
        return;
    }
    let plant = start_plant();
    let ecu = python_script(&["--duration", "3"]).spawn().unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let pid = plant.id() as libc::pid_t;
    let t0 = std::time::Instant::now();
    // SAFETY: kill(2) on the pid of a child we started and have not reaped.
    unsafe { libc::kill(pid, libc::SIGSTOP) };
    std::thread::sleep(Duration::from_millis(100));
    // SAFETY: as above.
    unsafe { libc::kill(pid, libc::SIGCONT) };
    let stopped = t0.elapsed();
    let ecu = json_of(&ecu.wait_with_output().unwrap(), "python ECU");
    std::thread::sleep(Duration::from_millis(300));
    let plant = json_of(&common::stop_like_ctrl_c(plant), "rollplant run");
    println!("stopped for {:.1} ms", stopped.as_secs_f64() * 1e3);
    println!("python ECU: {ecu}");
    println!(
        "plant: ticks {}, caught-up steps {}, skipped {}, re-anchorings {}, model {} s, wall {} s, \
         rejected {}, synchronising {}, timeouts {}, rx_drops {}, transport {}",
        plant["ticks"],
        plant["caught_up_steps"],
        plant["skipped_releases"],
        plant["reanchors"],
        plant["model_time_s"],
        plant["wall_time_s"],
        plant["rejected"],
        plant["synchronising"],
        plant["timeouts"],
        plant["rx_drops"],
        plant["transport"]
    );
    let (_, rejected) = accounted(&plant, &ecu);
    let flood = pair(&plant, "rejected", "flood");
    let jumps = pair(&plant, "rejected", "counter jump");
    assert_eq!(flood, 0, "the backlog after the stall is no flood");
    // Each CounterJump must be one of the ECU's own pauses of more than 15 periods, and each
    // such pause of more than 16 ms must be one.
    let (g14, g16) = (count(&ecu, "gaps_over_14ms"), count(&ecu, "gaps_over_16ms"));
    assert!(
        (g16..=g14).contains(&jumps),
        "{jumps} CounterJumps; the ECU paused > 16 ms {g16} times, > 14 ms {g14} times"
    );
    if g14 <= 1 {
        assert!(jumps <= 1);
    }
    assert_eq!(rejected, flood + jumps, "no other rejection");
    // None at start (the steering is waiting until the ECU's first frame), one at the end (the
    // plant runs on 300 ms after the ECU stopped), and one per ECU pause beyond the 50 ms
    // timeout: none for the stall.
    let timeouts = pair(&plant, "timeouts", "STEER_CMD");
    assert_eq!(
        timeouts,
        1 + count(&ecu, "gaps_over_50ms"),
        "CommandTimeouts"
    );
    let caught_up = plant["caught_up_steps"].as_u64().unwrap();
    assert!(
        caught_up >= 90,
        "caught-up steps {caught_up} after a 100 ms stall"
    );
    // The catch-up bound is 250 ms: only a stall of the plant's loop longer than that (the
    // SIGSTOP and the machine's own delay together, measured by the loop) may re-anchor.
    let longest_ms = common::explain::stalls_of(&plant).longest_ms();
    println!("the plant loop's longest stall: {longest_ms:.1} ms");
    if longest_ms > 250.0 {
        println!(
            "beyond the 250 ms catch-up bound: {} re-anchorings and {} skipped releases are the \
             loop's answer to it, not judged",
            plant["reanchors"], plant["skipped_releases"]
        );
        return;
    }
    assert_eq!(plant["reanchors"], 0);
    // Caught up: every release of the wall-clock grid ran (none skipped, none re-anchored), so
    // model time ends on the grid; what is left of wall time minus model time at the end is the
    // last tick's own wake-up lateness, the machine's, printed and not judged. (Without the
    // catch-up the model would end the stall's 100 ms behind, and releases would be skipped.)
    assert_eq!(
        plant["skipped_releases"], 0,
        "releases skipped: model time fell behind"
    );
    let lag = plant["wall_time_s"].as_f64().unwrap() - plant["model_time_s"].as_f64().unwrap();
    println!(
        "model time {:.3} ms behind wall time at the end (the last wake-up's lateness; the \
         plant's lateness p99 {} us, max {} us)",
        lag * 1e3,
        plant["lateness_us"]["p99"],
        plant["lateness_us"]["max"]
    );
}

#[test]
fn a_junk_flood_beside_the_ecu_loses_no_command_and_blames_no_counter_jump() {
    if !netns::enter("a_junk_flood_beside_the_ecu_loses_no_command_and_blames_no_counter_jump") {
        return;
    }
    let plant = start_plant();
    // 5000 malformed datagrams per second in bursts of 200: 40 ms apart, each well over the
    // 64 per millisecond that once stopped the plant's reading.
    let junk = python_script(&[
        "--junk-only",
        "--duration",
        "3.2",
        "--junk-rate",
        "5000",
        "--junk-burst",
        "200",
    ])
    .spawn()
    .unwrap();
    std::thread::sleep(Duration::from_millis(100));
    let ecu = python_script(&["--duration", "3"]).output().unwrap();
    let junk = json_of(&junk.wait_with_output().unwrap(), "junk sender");
    let ecu = json_of(&ecu, "python ECU");
    std::thread::sleep(Duration::from_millis(300));
    let plant = json_of(&common::stop_like_ctrl_c(plant), "rollplant run");
    println!("junk: {junk}\npython ECU: {ecu}");
    println!(
        "plant: ticks {}, overruns {}, caught-up steps {}, rejected {}, synchronising {}, \
         rx_drops {}, transport {}",
        plant["ticks"],
        plant["overruns"],
        plant["caught_up_steps"],
        plant["rejected"],
        plant["synchronising"],
        plant["rx_drops"],
        plant["transport"]
    );
    let junk_sent = junk["junk_sent"].as_u64().unwrap();
    assert!(junk_sent >= 10_000, "junk sent {junk_sent}");
    let t = &plant["transport"];
    let skipped = t["malformed"].as_u64().unwrap() + t["ignored"].as_u64().unwrap();
    let drops = plant["rx_drops"].as_u64().unwrap();
    assert_eq!(
        drops, 0,
        "kernel drops with a {} byte buffer",
        t["rx_buffer_bytes"]
    );
    assert_eq!(skipped, junk_sent, "every junk datagram read and counted");
    let (accepted, rejected) = accounted(&plant, &ecu);
    let jumps = pair(&plant, "rejected", "counter jump");
    let g14 = count(&ecu, "gaps_over_14ms");
    assert!(
        jumps <= g14,
        "{jumps} CounterJumps blamed on the ECU; it paused > 14 ms only {g14} times"
    );
    assert_eq!(rejected, jumps, "no other rejection");
    if g14 == 0 {
        assert_eq!(jumps, 0);
    }
    assert!(accepted > 2900, "{accepted}");
}
