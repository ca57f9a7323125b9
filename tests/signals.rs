//! SIGTERM and SIGHUP stop `rollplant run` like Ctrl-C: at a tick boundary, logs flushed and
//! complete, the summary printed, exit status 0; the candump log of a stopped run replays.

use std::process::{Command, Stdio};
use std::time::Duration;

fn stopped_by(signal: libc::c_int, name: &str) {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("signal-{name}"));
    std::fs::create_dir_all(&dir).unwrap();
    let log = dir.join("run.log");
    let csv = dir.join("run.csv");
    let bin = env!("CARGO_BIN_EXE_rollplant");
    let child = Command::new(bin)
        .args([
            "run",
            "--interface",
            "virtual",
            "--speed-kmh",
            "75",
            "--json",
        ])
        .args([
            "--no-fifo",
            "--no-mlock",
            "--no-affinity",
            "--no-dma-latency",
        ])
        .arg("--candump")
        .arg(&log)
        .arg("--csv")
        .arg(&csv)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    // SAFETY: kill(2) on the pid of a child we started and have not reaped.
    unsafe { libc::kill(child.id() as libc::pid_t, signal) };
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{name}: {}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value =
        serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{name}: summary: {e}"));
    let ticks = summary["ticks"].as_u64().unwrap();
    assert!(ticks > 500, "{name}: {ticks} ticks");
    // Complete logs: the CSV has a header and one whole line per tick, the candump log replays.
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(
        text.ends_with('\n'),
        "{name}: the CSV ends with a whole line"
    );
    assert_eq!(
        text.lines().count() as u64,
        ticks + 1,
        "{name}: one CSV row per tick"
    );
    let replay = Command::new(bin)
        .args(["replay", "--speed-kmh", "75", "--log"])
        .arg(&log)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&replay.stdout);
    assert!(replay.status.success(), "{name}: replay: {said}");
    assert!(
        said.contains(&format!("replayed {ticks} ticks")),
        "{name}: {said}"
    );
    println!("{name}: {ticks} ticks, {said}");
}

#[test]
fn sigterm_stops_a_run_like_ctrl_c() {
    stopped_by(libc::SIGTERM, "SIGTERM");
}

#[test]
fn sighup_stops_a_run_like_ctrl_c() {
    stopped_by(libc::SIGHUP, "SIGHUP");
}
