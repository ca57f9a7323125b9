//! `rollplant ecu` that loses its plant mid-run (the plant is killed) says "plant lost at T s"
//! and exits non-zero: a run it could not complete is never a success. Over udp_multicast, in
//! its own network namespace (see common/netns.rs).

mod common;

use std::process::{Command, Stdio};
use std::time::Duration;

use common::{NO_RT, netns};

const GROUP: &str = "239.74.163.2";

#[test]
fn an_ecu_that_loses_its_plant_says_when_and_fails() {
    if !netns::enter("an_ecu_that_loses_its_plant_says_when_and_fails") {
        return;
    }
    let bin = env!("CARGO_BIN_EXE_rollplant");
    let mut plant = Command::new(bin)
        .args(["run", "--interface", "udp_multicast", "--channel", GROUP])
        .args(["--speed-kmh", "75"])
        .args(NO_RT)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let ecu = Command::new(bin)
        .args(["ecu", "--interface", "udp_multicast", "--channel", GROUP])
        .args([
            "--maneuver",
            "paper-fig5",
            "--speed-kmh",
            "75",
            "--duration",
            "8",
        ])
        .args(["--connect-timeout", "1"])
        .args(NO_RT)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs(3));
    plant.kill().unwrap();
    plant.wait().unwrap();
    let out = ecu.wait_with_output().unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    println!("{stdout}{stderr}");
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("plant lost at"), "{stderr}");
    assert!(stdout.contains("PLANT LOST"), "{stdout}");
    // The plant was killed about 3 s after the start, of which the ECU spent some listening and
    // resetting: it was lost between 0.5 and 3 s into the run (3.2 for the processes' start skew).
    let at: f64 = stderr
        .split("plant lost at ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|t| t.parse().ok())
        .unwrap();
    assert!((0.5..3.2).contains(&at), "lost at {at} s");
}
