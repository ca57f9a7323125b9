//! The project's Python environment (.venv, made by scripts/python-env.sh) with python-can.

use std::path::PathBuf;
use std::process::Command;

/// `.venv/bin/python`, after checking it has python-can 4.6 and msgpack; panics with the fix.
pub fn venv_python() -> PathBuf {
    let py = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    let fix = "run scripts/python-env.sh to create .venv with the pinned python-can and msgpack";
    assert!(py.exists(), "{} is missing: {fix}", py.display());
    let out = Command::new(&py)
        .args(["-c", "import can, msgpack; print(can.__version__)"])
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}; {fix}", py.display()));
    let version = String::from_utf8_lossy(&out.stdout).trim().to_owned();
    assert!(
        out.status.success() && version.starts_with("4.6"),
        "{} has no python-can 4.6.x with msgpack (got {version:?}, {}): {fix}",
        py.display(),
        String::from_utf8_lossy(&out.stderr).trim()
    );
    py
}
