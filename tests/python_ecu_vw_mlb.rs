//! A vehicle maker's database end to end: `rollplant run --bus hil-config/bus/vw-mlb.toml` over
//! udp_multicast, driven by a python-can ECU (tests/python/ecu_vw_mlb.py) that knows only
//! dbc/opendbc/vw_mlb.dbc: cantools encodes its LWI_01 (sign-magnitude steering angle) and the
//! autosar-e2e package writes its AUTOSAR E2E Profile 2 checksum. The plant must accept every
//! frame, the roll and lateral acceleration the ECU decodes must agree with `simulate` of the same
//! rule, and the plant's log must replay bit for bit. Runs in its own network namespace.

mod common;

use std::path::Path;
use std::process::{Command, Stdio};

use common::netns;
use rollplant::maneuver::SteeringRule;
use rollplant::model::{BarMode, Vehicle, VehicleParams};
use rollplant::sim::{SimSettings, Summary, simulate};

const GROUP: &str = "239.74.163.2";
const DURATION: f64 = 3.0;

#[test]
fn a_python_can_ecu_on_the_vw_mlb_database_drives_the_plant() {
    if !netns::enter("a_python_can_ecu_on_the_vw_mlb_database_drives_the_plant") {
        return;
    }
    let py = common::python();
    let repo = common::repo();
    let bin = env!("CARGO_BIN_EXE_rollplant");
    // The shipped profile, except that the roll stand-in ESP_04 goes out every tick: then every
    // tick of the run is in the plant's log and the lockstep replay below is exact (with 20 ms
    // only, the log cannot say which tick read a frame between two publishing ticks; see
    // src/plant/replay.rs).
    let tmp = Path::new(env!("CARGO_TARGET_TMPDIR"));
    let shipped = std::fs::read_to_string(repo.join("hil-config/bus/vw-mlb.toml")).unwrap();
    let every_tick = shipped
        .replace(
            "dbc = \"../../dbc/opendbc/vw_mlb.dbc\"",
            &format!("dbc = {:?}", repo.join("dbc/opendbc/vw_mlb.dbc")),
        )
        .replace(
            "[messages.\"ESP_04\"]\nperiod_s = 0.02",
            "[messages.\"ESP_04\"]\nperiod_s = 0.001",
        );
    assert_ne!(every_tick, shipped);
    let profile = tmp.join("vw-mlb-every-tick.toml");
    std::fs::write(&profile, every_tick).unwrap();
    let log = tmp.join("vw-mlb-plant.log");
    let plant = Command::new(bin)
        .args(["run", "--interface", "udp_multicast", "--channel", GROUP])
        .arg("--bus")
        .arg(&profile)
        .args(["--speed-kmh", "75", "--bar", "passive", "--json"])
        .args([
            "--no-fifo",
            "--no-mlock",
            "--no-affinity",
            "--no-dma-latency",
        ])
        .arg("--candump")
        .arg(&log)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start rollplant run");
    let ecu = Command::new(&py)
        .arg(repo.join("tests/python/ecu_vw_mlb.py"))
        .args(["--channel", GROUP])
        .arg("--dbc")
        .arg(repo.join("dbc/opendbc/vw_mlb.dbc"))
        .arg("--rule")
        .arg(repo.join("hil-config/maneuvers/paper-fig5.csv"))
        .args(["--duration", &DURATION.to_string()])
        .output()
        .expect("run the python ECU");
    let plant = common::stop_like_ctrl_c(plant);
    eprint!("{}", String::from_utf8_lossy(&ecu.stderr));
    assert!(ecu.status.success(), "the python ECU failed");
    assert!(
        plant.status.success(),
        "rollplant run: {}",
        String::from_utf8_lossy(&plant.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&plant.stdout).expect("run --json");
    let r: serde_json::Value =
        serde_json::from_slice(&ecu.stdout).expect("one JSON object from the ECU");
    println!("python ECU: {r}");
    println!(
        "plant: frames in {}, rejected {}, frames out {}",
        summary["frames_in"], summary["rejected"], summary["frames_out"]
    );

    // Every LWI_01 python sent was accepted: cantools' sign-magnitude encoding and
    // autosar-e2e's Profile 2 checksum are what the plant checks.
    let rejected: u64 = summary["rejected"]
        .as_array()
        .unwrap()
        .iter()
        .map(|kv| kv[1].as_u64().unwrap())
        .sum();
    // Python is no real-time sender: a pause of more than 15 LWI_01 periods (150 ms, less 1 ms
    // for where in its loop a send falls) with the counter stepping on is a CounterJump by
    // arrival time, and each may cost one frame; nothing else may be rejected.
    let jumps = summary["rejected"]
        .as_array()
        .unwrap()
        .iter()
        .find(|kv| kv[0] == "counter jump")
        .map_or(0, |kv| kv[1].as_u64().unwrap());
    let pauses = r["send_gaps_ms"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|g| g.as_f64().unwrap() > 149.0)
        .count() as u64;
    assert_eq!(rejected, jumps, "{}", summary["rejected"]);
    assert!(
        jumps <= pauses,
        "{jumps} CounterJumps, but Python paused for more than 149 ms only {pauses} times"
    );
    let accepted = summary["frames_in"][0][1].as_u64().unwrap();
    let sent = r["sent"].as_u64().unwrap();
    assert_eq!(summary["frames_in"][0][0], "LWI_01");
    assert!(
        accepted >= sent * 95 / 100 && accepted <= sent,
        "accepted {accepted} of {sent}"
    );
    assert!(r["esp02"].as_u64().unwrap() > 100 && r["esp04"].as_u64().unwrap() > 2000);

    // Against `simulate` of the same rule. The plant held each LWI_01 for its 10 ms and rounded
    // it to 0.1 deg at the handwheel (0.00625 deg at the road wheels); Python's sleep jitter moves
    // the steering by a few ms more. That shifts the peaks in time and changes them by at most
    // the steering delay times the slopes: 0.05 deg of roll and 2 % of the lateral acceleration,
    // plus half an output step (0.002 deg, 0.01 g).
    let rule = SteeringRule::load("paper-fig5").unwrap();
    let settings = SimSettings {
        speed: 75.0 / 3.6,
        bar_mode: BarMode::Passive,
        hold_speed: true,
        dt: 1e-3,
        duration: DURATION,
    };
    let (samples, _) = simulate(&Vehicle::new(VehicleParams::paper()), &rule, &settings).unwrap();
    let offline = Summary::of(&samples);
    let roll = r["max_roll_deg"]["value"].as_f64().unwrap().abs();
    let lat = r["max_lateral_accel_mps2"]["value"].as_f64().unwrap().abs();
    println!(
        "max |roll| {roll:.3} deg (simulate {:.3}), max |lateral accel| {lat:.3} m/s^2 (simulate {:.3})",
        offline.max_roll_deg, offline.max_lateral_accel_mps2
    );
    assert!(
        (roll - offline.max_roll_deg).abs() <= 0.05 + 0.001,
        "roll {roll} vs {}",
        offline.max_roll_deg
    );
    let lat_tol = 0.02 * offline.max_lateral_accel_mps2 + 0.5 * 0.01 * 9.80665;
    assert!(
        (lat - offline.max_lateral_accel_mps2).abs() <= lat_tol,
        "lateral accel {lat} vs {} (tolerance {lat_tol})",
        offline.max_lateral_accel_mps2
    );

    // The plant's own log replays in lockstep on the same profile, bit for bit.
    let replay = Command::new(bin)
        .args(["replay", "--speed-kmh", "75", "--bar", "passive"])
        .arg("--bus")
        .arg(&profile)
        .arg("--log")
        .arg(&log)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&replay.stdout);
    println!("replay: {text}");
    assert!(
        replay.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&replay.stderr)
    );
    assert!(text.contains(", 0 differ"), "{text}");
}
