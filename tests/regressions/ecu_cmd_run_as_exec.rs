//! `--ecu-cmd CMD` ran `sh -c "exec CMD"`, not the shell command the README promises: `echo
//! started; sleep 30` "ended at start", `trap '' TERM; ...` failed, `sleep 0.5; exit 3` was
//! reported as exit status 0, SIGTERM reached only the direct child (a grandchild outlived the
//! suite), and an ECU that printed 100 MB put all of it into the one-line reason. It now runs
//! `sh -c CMD` in a process group of its own, which gets SIGTERM and then SIGKILL.

use std::process::{Command, Output};
use std::time::{Duration, Instant};

/// One passive case of 0.5 s: the ECU process need not say anything.
const SUITE: &str = r#"name = "ecu-cmd"
[[case]]
name = "passive"
maneuver = "paper-fig5"
speed_kmh = 60
bar = "passive"
duration_s = 0.5
[[case.expect]]
metric = "max_roll_deg"
max = 90
"#;

fn run(name: &str, cmd: &str) -> (Output, Duration) {
    let dir = std::env::temp_dir().join(format!("rollplant-regress-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let suite = dir.join("suite.toml");
    std::fs::write(&suite, SUITE).unwrap();
    let t0 = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .current_dir(&dir)
        .args(["test", "--no-fifo", "--no-mlock", "--ecu-cmd", cmd])
        .arg(&suite)
        .output()
        .unwrap();
    (out, t0.elapsed())
}

/// The suite ran (its one case passed or failed: what is checked here is the ECU process, not
/// the real-time run's verdict), rather than being refused.
fn assert_ran(out: &Output) {
    assert!(
        matches!(out.status.code(), Some(0 | 1)),
        "{:?}: {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Whether `pid` is a live process (a zombie waiting for an init that does not reap, as in
/// some containers, is not).
fn alive(pid: i32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| Some(s.rsplit_once(") ")?.1.starts_with('Z')))
        .is_some_and(|zombie| !zombie)
}

#[test]
fn a_shell_command_runs_whole_and_its_grandchildren_end_with_the_suite() {
    let pidfile = std::env::temp_dir().join(format!(
        "rollplant-regress-grandchild-{}.pid",
        std::process::id()
    ));
    let cmd = format!(
        "echo started; sleep 300 & echo $! > {}; wait",
        pidfile.display()
    );
    let (out, _) = run("grandchild", &cmd);
    assert_ran(&out);
    let pid: i32 = std::fs::read_to_string(&pidfile)
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    let _ = std::fs::remove_file(&pidfile);
    assert!(
        !alive(pid),
        "the ECU's grandchild (pid {pid}) outlived the suite"
    );
}

#[test]
fn an_ecu_that_ignores_sigterm_is_killed_after_the_grace_time() {
    let pidfile =
        std::env::temp_dir().join(format!("rollplant-regress-trap-{}.pid", std::process::id()));
    let cmd = format!("trap '' TERM; echo $$ > {}; sleep 300", pidfile.display());
    let (out, took) = run("trap", &cmd);
    assert_ran(&out);
    let pid: i32 = std::fs::read_to_string(&pidfile)
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    let _ = std::fs::remove_file(&pidfile);
    assert!(
        !alive(pid),
        "the ECU's shell (pid {pid}) outlived the suite"
    );
    // 0.5 s start check, the 0.5 s case with its set-up, the 2 s grace: well under a minute.
    assert!(took < Duration::from_secs(60), "took {took:?}");
}

#[test]
fn an_ecu_that_ends_at_start_is_reported_with_its_real_status_and_its_last_lines() {
    let (out, _) = run("exit3", "seq 1 2000000; sleep 0.1; exit 3");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("ended at start") && err.contains("exit status: 3"),
        "{err}"
    );
    assert!(err.contains("1999999 | 2000000"), "the last lines: {err}");
    assert!(
        err.len() < 2_000,
        "a one-line reason, not the output: {} bytes",
        err.len()
    );
}
