//! A log that cannot be written (`/dev/full`: every write fails with ENOSPC) is reported at once,
//! not after the run: a warning on stderr while the run goes on, LogWriteError in the faults,
//! the other logs complete, the summary printed, and exit status 4 (the log is incomplete).

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

struct Outcome {
    /// stderr lines with the time since the start at which each arrived.
    stderr: Vec<(Duration, String)>,
    status: std::process::ExitStatus,
    summary: serde_json::Value,
    wall: Duration,
}

/// Runs `rollplant run` for 3 s on the virtual bus with `logs`, reading stderr as it comes.
fn run_with(logs: &[&str]) -> Outcome {
    run_in(Command::new(env!("CARGO_BIN_EXE_rollplant")), logs)
}

/// Runs `rollplant run` with a tmpfs of 16 KiB mounted on `dir` (a private mount namespace:
/// util-linux `unshare`), so that a log written there fills it up mid-run.
fn run_with_small_disk(dir: &Path, logs: &[&str]) -> Outcome {
    let mut cmd = Command::new("unshare");
    cmd.args(["--map-root-user", "--mount", "sh", "-c"])
        .arg("mount -t tmpfs -o size=16k rollplant-full \"$1\" && shift && exec \"$@\"")
        .arg("sh")
        .arg(dir)
        .arg(env!("CARGO_BIN_EXE_rollplant"));
    run_in(cmd, logs)
}

fn run_in(mut cmd: Command, logs: &[&str]) -> Outcome {
    let start = Instant::now();
    let mut child = cmd
        .args(["run", "--duration", "3", "--json"])
        .args(["--no-fifo", "--no-mlock", "--no-dma-latency"])
        .args(logs)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start rollplant run");
    let err = child.stderr.take().unwrap();
    let (tx, rx) = mpsc::channel();
    let reader = std::thread::spawn(move || {
        for l in BufReader::new(err).lines().map_while(Result::ok) {
            let _ = tx.send((start.elapsed(), l));
        }
    });
    let out = child.wait_with_output().unwrap();
    let wall = start.elapsed();
    reader.join().unwrap();
    let stderr: Vec<_> = rx.try_iter().collect();
    for (t, l) in &stderr {
        eprintln!("[{:7.3} s] {l}", t.as_secs_f64());
    }
    let summary = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "no JSON summary ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    });
    Outcome {
        stderr,
        status: out.status,
        summary,
        wall,
    }
}

/// When the first stderr line containing `needle` arrived.
fn first(o: &Outcome, needle: &str) -> Duration {
    o.stderr
        .iter()
        .find(|(_, l)| l.contains(needle))
        .unwrap_or_else(|| panic!("no {needle:?} on stderr"))
        .0
}

/// `what` names the log as the warning does ("CSV log /dev/full").
fn check_failed_run(o: &Outcome, what: &str) {
    let warned = first(o, &format!("warning: writing the {what}"));
    let started = first(o, "running; Ctrl-C stops");
    println!(
        "{what}: warning {:.0} ms after the run started, run ended {:.0} ms after it",
        (warned - started).as_secs_f64() * 1e3,
        (o.wall - started).as_secs_f64() * 1e3
    );
    // Early: within the first of the run's three seconds, not at its end.
    assert!(
        warned - started < Duration::from_secs(1),
        "warned {warned:?}, started {started:?}"
    );
    let line = &o
        .stderr
        .iter()
        .find(|(_, l)| l.contains("warning: writing"))
        .unwrap()
        .1;
    assert!(
        line.contains("No space left on device") && line.contains("incomplete"),
        "{line}"
    );
    assert_eq!(o.status.code(), Some(4), "{:?}", o.status);
    assert!(
        o.stderr
            .iter()
            .any(|(_, l)| l.contains("error: the run is complete but a log is incomplete")),
        "the exit says why"
    );
    let s = &o.summary;
    assert!(
        s["faults_seen"].as_str().unwrap().contains("LogWriteError"),
        "{s}"
    );
    assert_eq!(s["log_errors"].as_array().unwrap().len(), 1, "{s}");
    // The run went on to its end: every release of its 3 s ticked, or was skipped by a
    // re-anchoring after a stall the loop measured (a loaded machine stalled one run 664 ms).
    let releases = s["ticks"].as_u64().unwrap() + s["skipped_releases"].as_u64().unwrap();
    assert!(releases >= 2_900, "{s}");
    if s["skipped_releases"].as_u64().unwrap() > 0 {
        assert!(s["reanchors"].as_u64().unwrap() > 0, "{s}");
    }
}

#[test]
fn csv_on_a_full_disk_warns_at_once_and_the_candump_log_is_complete() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("log-write-error");
    std::fs::create_dir_all(&dir).unwrap();
    let candump = dir.join("csv-full.log");
    let o = run_with(&["--csv", "/dev/full", "--candump", candump.to_str().unwrap()]);
    check_failed_run(&o, "CSV log /dev/full");
    // The other log kept writing to the end: every frame sent is in it.
    let text = std::fs::read_to_string(&candump).unwrap();
    let sent = text.lines().filter(|l| l.ends_with(" T")).count() as u64;
    let frames_out = o.summary["transport"]["frames_out"].as_u64().unwrap();
    assert_eq!(sent, frames_out, "candump log lines vs frames out");
}

#[test]
fn candump_on_a_full_disk_warns_at_once_and_the_csv_is_complete() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("log-write-error");
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("candump-full.csv");
    let o = run_with(&["--candump", "/dev/full", "--csv", csv.to_str().unwrap()]);
    check_failed_run(&o, "candump log /dev/full");
    let rows = std::fs::read_to_string(&csv).unwrap().lines().count() as u64 - 1;
    assert_eq!(
        rows,
        o.summary["ticks"].as_u64().unwrap(),
        "one CSV row per tick"
    );
}

#[test]
fn mcap_filling_the_disk_mid_run_warns_at_once() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("log-write-error-small-disk");
    std::fs::create_dir_all(&dir).unwrap();
    let mcap = dir.join("run.mcap");
    let o = run_with_small_disk(&dir, &["--mcap", mcap.to_str().unwrap()]);
    check_failed_run(&o, &format!("MCAP recording {}", mcap.display()));
    let mcap = &o.summary["live"]["mcap"];
    assert!(
        mcap["written"].as_u64().unwrap() > 0,
        "it failed mid-run: {mcap}"
    );
    assert!(
        mcap["failed"].as_str().unwrap().contains("No space left"),
        "{mcap}"
    );
}

#[test]
fn a_log_that_cannot_even_start_fails_before_the_run() {
    // The MCAP header is written when the file is created: that fails before the first tick,
    // an error (exit 1), not an incomplete log.
    let out = Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .args(["run", "--duration", "3", "--mcap", "/dev/full"])
        .args(["--no-fifo", "--no-mlock", "--no-dma-latency"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("No space left on device"), "{stderr}");
    assert!(!stderr.contains("running;"), "{stderr}");
}

#[test]
fn logs_that_can_be_written_give_exit_0_and_no_log_write_error() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("log-write-error");
    std::fs::create_dir_all(&dir).unwrap();
    let (csv, candump) = (dir.join("ok.csv"), dir.join("ok.log"));
    let o = run_with(&[
        "--csv",
        csv.to_str().unwrap(),
        "--candump",
        candump.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{:?}", o.status);
    assert!(!o.stderr.iter().any(|(_, l)| l.contains("warning: writing")));
    let s = &o.summary;
    assert!(
        !s["faults_seen"].as_str().unwrap().contains("LogWriteError"),
        "{s}"
    );
    assert_eq!(s["log_errors"].as_array().unwrap().len(), 0);
}
