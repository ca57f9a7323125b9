//! A python-can ECU (tests/python/ecu_udp.py: python-can's `udp_multicast` bus, cantools with
//! dbc/rollplant.dbc) drives the `rollplant run` binary over udp_multicast through paper-fig5 and
//! checks the roll angles it decodes against the offline run (the script states the tolerances
//! and why). Runs in its own network namespace (see common/netns.rs).

mod common;

use std::path::Path;
use std::process::{Command, Stdio};

use common::netns;

const GROUP: &str = "239.74.163.2";

#[test]
fn python_can_ecu_drives_rollplant_run_through_paper_fig5() {
    if !netns::enter("python_can_ecu_drives_rollplant_run_through_paper_fig5") {
        return;
    }
    let py = common::python();
    let bin = env!("CARGO_BIN_EXE_rollplant");
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("python-ecu");
    std::fs::create_dir_all(&out).unwrap();
    let plant = Command::new(bin)
        .args(["run", "--interface", "udp_multicast", "--channel", GROUP])
        .args(["--speed-kmh", "75", "--bar", "passive", "--json"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start rollplant run");
    let repo = common::repo();
    let steer_timeout_s = common::bus::Bus::new()
        .profile
        .input_timeout(rollplant::bus::quantity::Input::RoadWheelAngle)
        .expect("STEER_CMD is supervised")
        .as_secs_f64();
    let ecu = Command::new(&py)
        .arg(repo.join("tests/python/ecu_udp.py"))
        .args(["--channel", GROUP])
        .arg("--dbc")
        .arg(common::dbc_path())
        .arg("--rule")
        .arg(repo.join("hil-config/maneuvers/paper-fig5.csv"))
        .args([
            "--rule-name",
            "paper-fig5",
            "--speed-kmh",
            "75",
            "--duration",
            "3",
        ])
        .args(["--rollplant", bin])
        .arg("--steer-timeout-s")
        .arg(steer_timeout_s.to_string())
        .arg("--out")
        .arg(&out)
        .output()
        .expect("run the python ECU");
    // Ctrl-C, as a user stops the plant: it ends at a tick boundary and prints its summary.
    let plant = common::stop_like_ctrl_c(plant);
    let report = String::from_utf8_lossy(&ecu.stdout);
    eprint!("{}", String::from_utf8_lossy(&ecu.stderr));
    println!("python ECU: {report}");
    assert!(
        plant.status.success(),
        "rollplant run: {}\n{}",
        plant.status,
        String::from_utf8_lossy(&plant.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&plant.stdout).expect("run --json");
    println!(
        "plant: {} ticks, {} overruns, frames in {}, rejected {}",
        summary["ticks"], summary["overruns"], summary["frames_in"], summary["rejected"]
    );
    assert!(
        ecu.status.success(),
        "the python ECU's checks failed: {report}"
    );
    let r: serde_json::Value = serde_json::from_str(report.trim()).expect("JSON from the ECU");
    assert_eq!(r["samples"], r["expected_samples"]);
    // The plant loop's own stalls, which explain what a stall of it does: 16 or more commands
    // read in one tick (the exact check then stops there).
    let plant_longest_ms = common::explain::stalls_of(&summary).longest_ms();
    println!("the plant loop's longest stall: {plant_longest_ms:.1} ms");
    let python_timeouts = r["python_pauses_over_timeout_ms"].as_array().unwrap();
    let stopped_by = r["exact_check_stopped_by"].as_str().unwrap_or_default();
    if let Some(t) = r["exact_check_until_s"].as_f64() {
        println!("the exact check stopped at {t} s: {stopped_by}");
    }
    if stopped_by.starts_with("Python paused") {
        // Measured by Python on its own clock, printed above with the length of each pause.
        assert!(!python_timeouts.is_empty(), "{report}");
    } else if let Some(t) = r["exact_check_until_s"].as_f64() {
        assert!(
            plant_longest_ms >= 14.0,
            "the plant read 16+ commands in one tick at {t} s, yet its loop never stalled for \
             14 ms (longest {plant_longest_ms} ms)"
        );
    }
    assert_eq!(r["bad_frames"], 0);
    let rejected = |kind: Option<&str>| -> u64 {
        summary["rejected"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|kv| kind.is_none_or(|k| kv[0] == k))
            .map(|kv| kv[1].as_u64().unwrap())
            .sum()
    };
    // Python is no real-time sender: each of its own pauses of more than 15 periods (it sends
    // on with the next counter) is a CounterJump by arrival time; nothing else (a backlog after
    // a plant stall arrived at Python's rate: no Flood, tests/arrival_udp.rs).
    let pauses = r["python_pauses_over_14ms_all"].as_u64().unwrap();
    let jumps = rejected(Some("counter jump"));
    assert_eq!(
        rejected(None),
        jumps,
        "the plant rejected frames python-can sent: {}",
        summary["rejected"]
    );
    assert!(
        jumps <= pauses,
        "{jumps} CounterJumps, but Python paused for more than 14 ms only {pauses} times"
    );
}
