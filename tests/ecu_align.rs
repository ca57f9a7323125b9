//! `rollplant ecu --align` against a plant in another process: the ECU listens to the plant's
//! frames, puts its releases half a period after their arrivals, and says so; the steering round
//! trip is then about half a period, the same in each run, instead of whatever phase the two
//! processes' start gave. Over udp_multicast, in its own network namespace (see common/netns.rs).

mod common;

use std::process::{Command, Stdio};

use common::{NO_RT, netns};

const GROUP: &str = "239.74.163.2";

/// The ECU's `--json` report and the plant's `run --json` summary of one aligned run.
fn aligned_run(bin: &str) -> (serde_json::Value, serde_json::Value) {
    let plant = Command::new(bin)
        .args(["run", "--interface", "udp_multicast", "--channel", GROUP])
        .args(["--speed-kmh", "75", "--json"])
        .args(NO_RT)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let out = Command::new(bin)
        .args(["ecu", "--interface", "udp_multicast", "--channel", GROUP])
        .args(["--maneuver", "paper-fig5", "--speed-kmh", "75"])
        .args(["--duration", "2", "--align", "--json"])
        .args(NO_RT)
        .output()
        .unwrap();
    let plant = common::stop_like_ctrl_c(plant);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    (
        serde_json::from_slice(&out.stdout).unwrap(),
        serde_json::from_slice(&plant.stdout).expect("run --json"),
    )
}

#[test]
fn an_aligned_ecu_releases_half_a_period_after_the_plant() {
    if !netns::enter("an_aligned_ecu_releases_half_a_period_after_the_plant") {
        return;
    }
    let bin = env!("CARGO_BIN_EXE_rollplant");
    for _ in 0..2 {
        let (v, plant) = aligned_run(bin);
        let phase = &v["phase"];
        println!("{}", phase["how"]);
        assert_eq!(phase["offset_periods"].as_f64(), Some(0.5), "{v}");
        assert!(phase["how"].as_str().unwrap().contains("--align"), "{v}");
        assert_eq!(v["complete"].as_bool(), Some(true), "{v}");
        let l = &v["latency_us"];
        println!(
            "round trip p50 {} us, p99 {} us (SCHED_OTHER, both ways through the kernel's UDP)",
            l["p50"], l["p99"]
        );
        // Half the 1 ms period, plus the plant's wake-up and step and one UDP hop each way:
        // 400-700 us on a quiet machine (without the alignment it would be anywhere in
        // 0-1000 us). On a loaded one, by the union bound as in tests/bench_phase.rs, the
        // plant's own lateness and step p99 may add to it, the ECU's take from it.
        let p99 = |loop_: &serde_json::Value, what: &str| loop_[what]["p99"].as_f64().unwrap();
        let ecu = &v["ecu_loop"];
        let low = 400.0 - (p99(ecu, "lateness_us") + p99(ecu, "step_us"));
        let high = 700.0 + p99(&plant, "lateness_us") + p99(&plant, "step_us");
        let p50 = l["p50"].as_f64().unwrap();
        println!(
            "    within [{low:.1}, {high:.1}] us: plant lateness/step p99 {:.1}/{:.1} us, ECU \
             {:.1}/{:.1} us",
            p99(&plant, "lateness_us"),
            p99(&plant, "step_us"),
            p99(ecu, "lateness_us"),
            p99(ecu, "step_us")
        );
        assert!(
            (low..=high).contains(&p50),
            "round-trip p50 {p50} us outside [{low:.1}, {high:.1}] us"
        );
    }
}
