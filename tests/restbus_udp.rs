//! The rest of the vehicle on the bus, as a real client sees it: `rollplant run` with the Ford
//! profile's restbus (`hil-config/bus/ford-pscm.toml`: every message of the DBC the steering
//! module at the bench does not send) over udp_multicast, and a python-can listener that records
//! 5 s of it and judges each cyclic restbus message with cantools against the DBC: its median
//! period within one tick (1 ms) of GenMsgCycleTime, its frames CAN FD as the DBC's
//! VFrameFormat says, every signal decoded to its GenSigStartValue, and the five that carry
//! plant quantities (the engine's vehicle speed, the wheel speeds) at the plant's speed. In a
//! private network namespace (see common/netns.rs).

mod common;

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};

use common::netns;
use rollplant::bus::BusProfile;
use rollplant::can::SendKind;

const GROUP: &str = "239.74.163.9";

/// The plant's start speed, km/h (straight ahead, no ECU: it holds it).
const SPEED_KMH: f64 = 72.0;

/// The name of the signal of message `message` that `live` writes.
fn signal_name(
    profile: &BusProfile,
    message: &str,
    live: &rollplant::bus::restbus::Live,
) -> String {
    let m = profile.database().message(message).unwrap();
    m.signals()
        .iter()
        .find(|s| s.layout() == live.layout)
        .map(|s| s.name().to_owned())
        .unwrap()
}

#[test]
fn a_python_can_listener_finds_every_restbus_message_at_its_period_and_start_values() {
    let test = "a_python_can_listener_finds_every_restbus_message_at_its_period_and_start_values";
    if !netns::enter(test) {
        return;
    }
    let repo = common::repo();
    let profile_path = repo.join("hil-config/bus/ford-pscm.toml");
    let profile = BusProfile::load(Some(&profile_path)).unwrap();
    let cyclic: Vec<serde_json::Value> = profile
        .restbus()
        .messages
        .iter()
        .filter(|m| matches!(m.kind, SendKind::Cyclic | SendKind::CyclicAndOnEvent))
        .filter_map(|m| {
            // Straight ahead at the start speed every speed the plant has is that speed.
            let live: serde_json::Map<String, serde_json::Value> = m
                .live
                .iter()
                .map(|l| {
                    let name = signal_name(&profile, &m.name, l);
                    (name, (l.factor * SPEED_KMH + l.offset).into())
                })
                .collect();
            Some(serde_json::json!({
                "name": m.name,
                "id": m.id.raw(),
                "period_s": m.period?.as_secs_f64(),
                "fd": m.fd.0,
                "live": live,
            }))
        })
        .collect();
    assert!(
        cyclic.len() > 100,
        "{} cyclic restbus messages",
        cyclic.len()
    );
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("restbus-udp");
    std::fs::create_dir_all(&dir).unwrap();
    let expected = dir.join("expected.json");
    std::fs::write(&expected, serde_json::to_vec(&cyclic).unwrap()).unwrap();

    let mut listener = Command::new(common::python())
        .arg(repo.join("tests/python/restbus_listen.py"))
        .arg(repo.join("dbc/opendbc/ford_lincoln_base_pt.dbc"))
        .args([GROUP, "5.0"])
        .arg(&expected)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start the python-can listener");
    let mut lines = BufReader::new(listener.stdout.take().unwrap()).lines();
    assert_eq!(lines.next().unwrap().unwrap(), "LISTENING");
    let plant = Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .args(["run", "--bus"])
        .arg(&profile_path)
        .args(["--interface", "udp_multicast", "--channel", GROUP])
        .args([
            "--duration",
            "6",
            "--speed-kmh",
            &SPEED_KMH.to_string(),
            "--json",
        ])
        .args(["--no-fifo", "--no-mlock", "--no-dma-latency"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start rollplant run");
    let verdict: serde_json::Value =
        serde_json::from_str(&lines.next().expect("the listener's verdict").unwrap()).unwrap();
    assert!(listener.wait().unwrap().success());
    let plant = plant.wait_with_output().unwrap();
    assert!(
        plant.status.success(),
        "{}",
        String::from_utf8_lossy(&plant.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&plant.stdout).unwrap();
    let stalls = common::explain::stalls_of(&summary);
    println!(
        "the plant's loop: {} stalls over 2 periods, longest {:.1} ms",
        stalls.count,
        stalls.longest_ms()
    );
    let mut bad = Vec::new();
    let mut explained = Vec::new();
    let mut worst: (f64, &str) = (0.0, "");
    for e in &cyclic {
        let name = e["name"].as_str().unwrap();
        let r = &verdict["messages"][name];
        let period = e["period_s"].as_f64().unwrap();
        let frames = r["frames"].as_u64().unwrap();
        // A message slower than half the window: heard at least once.
        if period > 2.5 {
            if frames == 0 {
                bad.push(format!("{name}: not heard in 5 s (period {period} s)"));
            }
        } else {
            // Every frame between the first and the last heard: none lost, none repeated. A
            // loop that stalls catches up and sends the frames late, not fewer, so only a stall
            // at the window's start or end can put a burst of up to its length in periods
            // inside the window and its cause outside.
            let span = r["span_s"].as_f64().unwrap_or(0.0);
            let want = (span / period).round() as u64 + 1;
            let burst = (stalls.longest_ms() * 1e-3 / period).ceil() as u64;
            if frames < 3 || frames.abs_diff(want) > 1 + burst {
                bad.push(format!(
                    "{name}: {frames} frames over {span:.3} s at {period} s (want {want}, \
                     longest stall {:.1} ms)",
                    stalls.longest_ms()
                ));
                continue;
            }
            if frames.abs_diff(want) > 1 {
                explained.push(format!("{name}: {frames} frames for {want}"));
            }
            // The median period within one tick; off by more only where the plant's stalls
            // (each moving at most two gaps: the long one and the catch-up) can move the
            // median of this few gaps.
            let median = r["median_period_s"].as_f64().unwrap();
            let off = (median - period).abs();
            if off > worst.0 {
                worst = (off, name);
            }
            let gaps = frames - 1;
            if off > 1e-3 {
                let k = stalls.longer_than(off);
                if gaps <= 4 * k {
                    explained.push(format!(
                        "{name}: median period {median:.4} s over {gaps} gaps, {k} stalls over {:.1} ms",
                        off * 1e3
                    ));
                } else {
                    bad.push(format!(
                        "{name}: median period {median:.4} s over {gaps} gaps, GenMsgCycleTime \
                         {period} s, {k} stalls longer than the {:.3} ms it is off",
                        off * 1e3
                    ));
                }
            }
        }
        if r["fd"] != e["fd"] {
            bad.push(format!(
                "{name}: FD {} on the bus, {} in the DBC",
                r["fd"], e["fd"]
            ));
        }
        for k in ["differ", "errors"] {
            for d in r[k].as_array().unwrap() {
                bad.push(format!("{name}: {k} {d}"));
            }
        }
    }
    println!(
        "{} cyclic restbus messages, the median period furthest from GenMsgCycleTime: {} by {:.3} ms; {} frames of {} other IDs (the mapped output, event messages)",
        cyclic.len(),
        worst.1,
        worst.0 * 1e3,
        verdict["other_frames"],
        verdict["other_ids"].as_object().unwrap().len()
    );
    assert!(
        bad.is_empty(),
        "{} problems:\n{}",
        bad.len(),
        bad.join("\n")
    );
}
