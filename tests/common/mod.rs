//! Finding and running the project's Python checkers (cantools, python-can) for tests.
//!
//! The interpreter is `$ROLLPLANT_PYTHON` if set, else `.venv/bin/python` at the repo root as
//! `scripts/python-env.sh` creates it. A missing interpreter or package fails the test with
//! instructions: these are the suite's independent checkers and must not be skipped silently.

#![allow(dead_code)]

pub mod alloc_count;
pub mod bus;
pub mod explain;
pub mod netns;
pub mod report;
pub mod transport;

use std::ffi::OsString;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

pub fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Runs the rollplant binary with `args` in the repo's root; its output.
pub fn rollplant(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .current_dir(repo())
        .args(args)
        .output()
        .unwrap()
}

/// The arguments of one rollplant command (`BenchArgs`, `RunArgs`, `EcuArgs`, ...) parsed from
/// `argv` as its command line would be (`argv[0]` is the command's name); exits with clap's
/// message when they do not parse, as the binary would.
pub fn args_of<A: clap::Args>(argv: impl IntoIterator<Item = impl Into<OsString> + Clone>) -> A {
    let command = A::augment_args(clap::Command::new("rollplant"));
    A::from_arg_matches(&command.get_matches_from(argv)).unwrap_or_else(|e| e.exit())
}

/// The flags that run a plant or an ECU without real-time set-up (no SCHED_FIFO, no mlock, no
/// CPU pinning, no DMA latency request), for tests on shared machines.
pub const NO_RT: [&str; 4] = [
    "--no-fifo",
    "--no-mlock",
    "--no-affinity",
    "--no-dma-latency",
];

/// The JSON a rollplant command printed (panicking with its output when it is none).
pub fn json_of(out: &std::process::Output) -> serde_json::Value {
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "{e}: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

pub fn dbc_path() -> PathBuf {
    repo().join("dbc/rollplant.dbc")
}

/// The Python interpreter that has cantools, python-can and msgpack (python-can's udp_multicast
/// needs it); panics with instructions if none.
pub fn python() -> PathBuf {
    let python = std::env::var_os("ROLLPLANT_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo().join(".venv/bin/python"));
    let ok = Command::new(&python)
        .args(["-c", "import cantools, can, msgpack"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    assert!(
        ok,
        "no Python with cantools, python-can and msgpack at {}: run scripts/python-env.sh (it creates \
         .venv with the pinned versions), or set ROLLPLANT_PYTHON to an interpreter that has them",
        python.display()
    );
    python
}

/// Runs `python args...` with `stdin` as input; returns stdout, panicking with stderr on failure.
pub fn run(args: &[&str], stdin: &str) -> String {
    let mut child = Command::new(python())
        .args(args)
        .current_dir(repo())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn python");
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(stdin.as_bytes())
        .expect("write to python");
    let out = child.wait_with_output().expect("wait for python");
    assert!(
        out.status.success(),
        "python {args:?} failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("python output is UTF-8")
}

/// Runs one of the scripts in tests/python with JSON in and out.
pub fn run_json(script: &str, args: &[&str], input: &serde_json::Value) -> serde_json::Value {
    let script = repo().join("tests/python").join(script);
    let mut all = vec![script.to_str().expect("UTF-8 path")];
    all.extend_from_slice(args);
    let out = run(&all, &input.to_string());
    serde_json::from_str(&out).unwrap_or_else(|e| panic!("bad JSON from {all:?}: {e}\n{out}"))
}

/// Stops a child the way a user does, with Ctrl-C (SIGINT), and waits for it up to 10 s (then
/// kills it); returns its output.
pub fn stop_like_ctrl_c(mut child: std::process::Child) -> std::process::Output {
    // SAFETY: kill(2) on the pid of a child we started and have not reaped.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) };
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
    while child.try_wait().unwrap().is_none() && std::time::Instant::now() < deadline {
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    if child.try_wait().unwrap().is_none() {
        let _ = child.kill();
    }
    child.wait_with_output().unwrap()
}
