//! A user's test script (tests/python/fault_ctrl_udp.py: python-can on udp_multicast, cantools
//! encoding FAULT_CTRL from dbc/rollplant.dbc) injects a +2 deg bias on RollAngle into a
//! running `rollplant run`: with `--allow-fault-injection` the plant's ROLL_STATE reads it in
//! the window, and only there, and PLANT_HEALTH shows InjectedFault, and a frame of no fault
//! kind is counted as invalid with a warning naming why; without the flag the plant refuses
//! every frame, counts them in its summary, warns once and publishes its own roll. `rollplant
//! replay --allow-fault-injection` reproduces the faulted run's log bit for bit; without the flag
//! it does not. Runs in its own
//! network namespace (see common/netns.rs).

mod common;

use std::process::{Command, Stdio};

use common::netns;

const GROUP: &str = "239.74.163.7";

fn candump_log(allow: bool) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("fault-ctrl-{allow}.log"))
}

fn run(allow: bool) -> (serde_json::Value, serde_json::Value, String) {
    let bin = env!("CARGO_BIN_EXE_rollplant");
    let mut plant = Command::new(bin);
    plant
        .args(["run", "--interface", "udp_multicast", "--channel", GROUP])
        .args(["--speed-kmh", "60", "--json"])
        .arg("--candump")
        .arg(candump_log(allow));
    if allow {
        plant.arg("--allow-fault-injection");
    }
    let plant = plant
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start rollplant run");
    let script = Command::new(common::python())
        .arg(common::repo().join("tests/python/fault_ctrl_udp.py"))
        .args(["--channel", GROUP, "--rollplant", bin])
        .arg("--dbc")
        .arg(common::dbc_path())
        .output()
        .expect("run the python script");
    // Stopped like Ctrl-C once the script is done (it waits until the plant has read its last
    // frame): a run of fixed length could end before a slow-starting script sends it.
    let plant = common::stop_like_ctrl_c(plant);
    assert!(
        script.status.success(),
        "the python script failed: {}",
        String::from_utf8_lossy(&script.stderr)
    );
    assert!(
        plant.status.success(),
        "rollplant run: {}\n{}",
        plant.status,
        String::from_utf8_lossy(&plant.stderr)
    );
    let seen: serde_json::Value =
        serde_json::from_slice(&script.stdout).expect("JSON from the script");
    let summary: serde_json::Value = serde_json::from_slice(&plant.stdout).expect("run --json");
    println!(
        "allow {allow}: script {seen}\n  plant fault_ctrl {}",
        summary["fault_ctrl"]
    );
    (
        seen,
        summary,
        String::from_utf8_lossy(&plant.stderr).into_owned(),
    )
}

#[test]
fn a_python_script_injects_a_fault_into_a_running_plant_only_when_allowed() {
    if !netns::enter("a_python_script_injects_a_fault_into_a_running_plant_only_when_allowed") {
        return;
    }
    let (seen, summary, stderr) = run(true);
    let n = |k: &str| seen[k].as_u64().unwrap();
    assert_eq!(summary["fault_ctrl"]["applied"], 2);
    assert_eq!(summary["fault_ctrl"]["refused"], 0);
    assert_eq!(summary["fault_ctrl"]["invalid"], 1);
    assert!(
        stderr.contains("a FAULT_CTRL frame was not taken: Kind 99 is no fault kind"),
        "{stderr}"
    );
    // ROLL_STATE every 1 ms over the 490 ms inside the window: python-can may lose a few of
    // them, so at least 90 % must be there, and every one read must carry the bias.
    assert!(n("in_window") >= 441, "{seen}");
    assert_eq!(n("in_window_biased"), n("in_window"), "{seen}");
    assert!(n("outside") > 400, "{seen}");
    assert_eq!(n("outside_biased"), 0, "{seen}");
    assert_eq!(seen["injected_fault_seen"], true);

    // The run's log replays bit for bit when the replay takes the FAULT_CTRL frames too (as
    // the log's sidecar says it should), and not without them: a copy of the log without its
    // sidecar, replayed without --allow-fault-injection.
    let bare = candump_log(true).with_extension("bare.log");
    std::fs::copy(candump_log(true), &bare).unwrap();
    let replay = |allow: bool| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_rollplant"));
        c.args(["replay", "--speed-kmh", "60", "--log"]);
        if allow {
            c.arg(candump_log(true)).arg("--allow-fault-injection");
        } else {
            c.arg(&bare);
        }
        let out = c.output().unwrap();
        println!(
            "replay allow {allow}: {}",
            String::from_utf8_lossy(&out.stdout)
                .lines()
                .next()
                .unwrap_or("")
        );
        out.status.success()
    };
    assert!(
        replay(true),
        "the replay with the faults does not reproduce the run"
    );
    assert!(
        !replay(false),
        "a replay without the faults reproduces the faulted run"
    );

    let (seen, summary, stderr) = run(false);
    assert_eq!(summary["fault_ctrl"]["refused"], 3);
    assert_eq!(
        stderr.matches("FAULT_CTRL refused").count(),
        1,
        "one warning for every refusal: {stderr}"
    );
    assert_eq!(summary["fault_ctrl"]["applied"], 0);
    assert!(n("in_window") > 0);
    let (biased, injected) = (
        seen["in_window_biased"].as_u64().unwrap(),
        &seen["injected_fault_seen"],
    );
    assert_eq!(biased, 0, "{seen}");
    assert_eq!(injected, false);
}
