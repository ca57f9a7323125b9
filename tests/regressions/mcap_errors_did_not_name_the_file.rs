//! An MCAP recording that could not be written said only "I/O error from writing, or reading a
//! compression stream: No space left on device": which file, it did not say. It does now.

use std::process::Command;

#[test]
fn a_failed_mcap_recording_names_its_file() {
    let out = Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .args([
            "simulate",
            "--maneuver",
            "step-steer",
            "--speed-kmh",
            "60",
            "--mcap",
            "/dev/full",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("/dev/full") && err.contains("No space left on device"),
        "{err}"
    );
}
