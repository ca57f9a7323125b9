//! A replay of a log whose timestamps go backwards, or that has no T lines (nothing the plant
//! sent), said only "N differ", with no line named. Each is now an error that says what is
//! wrong and where.

use std::process::Command;

/// The frames `simulate` publishes for a short step steer, as a candump log with `direction`.
fn log_lines(direction: &str) -> Vec<String> {
    let path =
        std::env::temp_dir().join(format!("rollplant-regress-sim-{}.log", std::process::id()));
    let out = Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .args([
            "simulate",
            "--maneuver",
            "step-steer",
            "--speed-kmh",
            "60",
            "--candump",
        ])
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    text.lines()
        .take(300)
        .map(|l| format!("{l} {direction}"))
        .collect()
}

fn replay(name: &str, lines: &[String]) -> String {
    let path = std::env::temp_dir().join(format!(
        "rollplant-regress-{name}-{}.log",
        std::process::id()
    ));
    std::fs::write(&path, lines.join("\n") + "\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .args(["replay", "--log"])
        .arg(&path)
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&path);
    assert!(!out.status.success(), "{name}: replayed");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn a_log_going_backwards_names_the_record() {
    let mut lines = log_lines("T");
    // Record 200 takes a time from before record 199's.
    let early = lines[0].split(' ').next().unwrap().to_owned();
    let rest = lines[199].split_once(' ').unwrap().1.to_owned();
    lines[199] = format!("{early} {rest}");
    let err = replay("backwards", &lines);
    assert!(
        err.contains("log record 200") && err.contains("older than record 199"),
        "{err}"
    );
}

#[test]
fn a_log_without_the_plants_frames_says_so() {
    let err = replay("no-t", &log_lines("R"));
    assert!(err.contains("no frames sent by the plant (T)"), "{err}");
}
