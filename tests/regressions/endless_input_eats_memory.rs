//! `replay --log /dev/zero` read one endless line into memory (6 GB in 20 s), and a steering
//! rule named `/dev/zero` would have done the same. Each reader now stops at the longest input
//! of its kind and names where.

use std::process::Command;
use std::time::{Duration, Instant};

fn rollplant(args: &[&str]) -> (std::process::Output, Duration) {
    let t0 = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .current_dir(super::common::repo())
        .args(args)
        .output()
        .unwrap();
    (out, t0.elapsed())
}

#[test]
fn an_endless_candump_log_is_a_line_length_error() {
    let (out, took) = rollplant(&["replay", "--log", "/dev/zero"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("line 1") && err.contains("longer than 4096 bytes"),
        "{err}"
    );
    println!("refused in {took:?} (4 kB read)");
}

#[test]
fn an_endless_steering_rule_is_a_size_error() {
    let (out, _) = rollplant(&["simulate", "--maneuver", "/dev/zero"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("/dev/zero is larger than"), "{err}");
}
