//! A strict, production-like ECU (examples/ecu/strict_ecu.py) against the restbus: `rollplant
//! test hil-config/tests/strict-ecu.toml --bus hil-config/bus/vw-mlb-abar.toml` in real time
//! over udp_multicast (in a network namespace of its own). With the restbus every case passes:
//! the ECU leaves degraded mode within its longest timeout at each case's start, re-enters it when
//! the case drops Klemmen_Status_01 or corrupts ESP_05's checksum, and leaves it again after,
//! printing which message put it there. Against the same profile without its `[restbus]` it never
//! leaves degraded mode, the case fails on `first_abar_cmd_s`, and the ECU names the five
//! missing messages.

mod common;

use std::path::Path;

use rollplant::campaign::BenchTiming;
use std::process::{Command, Output};

const GROUP: &str = "239.74.163.2";
const SUITE: &str = "hil-config/tests/strict-ecu.toml";
const RESTBUS: [&str; 5] = [
    "Klemmen_Status_01",
    "Motor_03",
    "Getriebe_03",
    "ESP_05",
    "Airbag_01",
];

fn run_suite(suite: &Path, profile: &Path, report: &Path) -> (Output, String) {
    let repo = common::repo();
    let ecu = format!(
        "{} examples/ecu/strict_ecu.py --profile hil-config/bus/vw-mlb-abar.toml",
        common::python().display()
    );
    let _ = std::fs::remove_dir_all(report);
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_rollplant"));
    cmd.current_dir(repo)
        .arg("test")
        .arg(suite)
        .arg("--bus")
        .arg(profile)
        .args(["--interface", "udp_multicast", "--channel", GROUP])
        .args(["--ecu-cmd", &ecu])
        .args([
            "--no-fifo",
            "--no-mlock",
            "--no-affinity",
            "--no-dma-latency",
        ])
        .arg("--report")
        .arg(report)
        .arg("--json");
    let out = cmd.output().unwrap();
    let ecu_output = std::fs::read_to_string(report.join("ecu-output.txt")).unwrap_or_default();
    println!(
        "{}\n{}\nECU output:\n{ecu_output}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out, ecu_output)
}

#[test]
fn the_strict_ecu_controls_only_while_the_whole_car_is_on_the_bus() {
    if !common::netns::enter("the_strict_ecu_controls_only_while_the_whole_car_is_on_the_bus") {
        return;
    }
    let repo = common::repo();
    let plain = std::fs::read_to_string(repo.join("hil-config/bus/vw-mlb.toml")).unwrap();
    let abar_path = repo.join("hil-config/bus/vw-mlb-abar.toml");
    let abar = std::fs::read_to_string(&abar_path).unwrap();
    assert!(
        abar.contains(&plain),
        "vw-mlb-abar.toml holds vw-mlb.toml verbatim"
    );
    let tmp = Path::new(env!("CARGO_TARGET_TMPDIR"));

    let (out, ecu) = run_suite(Path::new(SUITE), &abar_path, &tmp.join("strict-ecu"));
    let v = common::json_of(&out);
    let names: Vec<&str> = v["cases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "ecu-start",
            "car-complete",
            "terminal-status-dropped",
            "brake-checksum-corrupted"
        ]
    );
    // Every case passes, or each failed check is a late mode change that a stall measured in
    // the same run explains.
    let explained = assert_failures_explained(&v, &loop_gaps(&ecu));
    let status = if explained.is_empty() { 0 } else { 1 };
    assert_eq!(out.status.code(), Some(status), "{v}");
    // The ECU said why it fell back: the silenced message stale, the corrupted one invalid.
    assert!(ecu.contains("degraded: Klemmen_Status_01 stale"), "{ecu}");
    assert!(
        ecu.contains("ESP_05: ") && ecu.contains("checksum "),
        "{ecu}"
    );
    assert!(
        ecu.contains("active: every message present, fresh and valid"),
        "{ecu}"
    );

    // The same profile without its restbus: the plant sends only its own outputs.
    let start = abar.find("[restbus]\n").unwrap();
    let end = abar.find("# --- the active-bar ECU at the bench").unwrap();
    let without = format!("{}{}", &abar[..start], &abar[end..]).replace(
        "dbc = \"../../dbc/opendbc/vw_mlb.dbc\"",
        &format!("dbc = {:?}", repo.join("dbc/opendbc/vw_mlb.dbc")),
    );
    let no_restbus = tmp.join("vw-mlb-abar-no-restbus.toml");
    std::fs::write(&no_restbus, without).unwrap();
    // The shipped suite is refused on it: its faults name restbus messages the profile lacks.
    let (out, _) = run_suite(
        Path::new(SUITE),
        &no_restbus,
        &tmp.join("strict-ecu-refused"),
    );
    let why = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{why}");
    assert!(
        why.contains("`Klemmen_Status_01` is not a message the plant sends")
            && why.contains("the profile has no restbus"),
        "{why}"
    );
    // Its first case alone: the ECU never leaves degraded mode.
    let start_only = tmp.join("strict-ecu-start.toml");
    let shipped = std::fs::read_to_string(repo.join(SUITE)).unwrap();
    let first = &shipped[..shipped.find("[[case]]\nname = \"car-complete\"").unwrap()];
    std::fs::write(&start_only, first).unwrap();
    let (out, ecu) = run_suite(&start_only, &no_restbus, &tmp.join("strict-ecu-no-restbus"));
    let v = common::json_of(&out);
    assert_eq!(out.status.code(), Some(1), "{v}");
    let check = &v["cases"][0]["checks"][0];
    assert_eq!(check["metric"], "first_abar_cmd_s", "{v}");
    assert!(
        check["passed"] == false && check["measured"].is_null(),
        "{check}"
    );
    let never = ecu
        .lines()
        .find(|l| l.contains("never left degraded mode"))
        .unwrap_or_else(|| panic!("{ecu}"));
    for m in RESTBUS {
        assert!(never.contains(&format!("{m} missing")), "{m}: {never}");
    }
    assert!(
        !never.contains("ESP_04"),
        "the plant's own ESP_04 is there: {never}"
    );
}

/// The gaps of the ECU's own loop it printed: `(ended at, CLOCK_MONOTONIC s; ms)`.
fn loop_gaps(ecu_output: &str) -> Vec<(f64, f64)> {
    ecu_output
        .lines()
        .filter_map(|l| {
            let rest = l.strip_prefix("strict_ecu.py: loop gap ")?;
            let (ms, rest) = rest.split_once(" ms ending at CLOCK_MONOTONIC ")?;
            Some((rest.strip_suffix(" s")?.parse().ok()?, ms.parse().ok()?))
        })
        .collect()
}

/// The suite's windows leave 50 ms beyond the ECU's timeouts and its two-frame start (see
/// hil-config/tests/strict-ecu.toml): a stall of the ECU's loop or of the plant's (whose
/// restbus and ESP_04 it then sends late) longer than that can move a mode change out of its
/// window. Every failed check of a case must have such a stall measured within the case's span;
/// returns the failed checks so explained (it fails naming those that are not).
fn assert_failures_explained(v: &serde_json::Value, ecu_gaps: &[(f64, f64)]) -> Vec<String> {
    const SLACK_MS: f64 = 50.0;
    let (mut explained, mut unexplained) = (Vec::new(), Vec::new());
    for case in v["cases"].as_array().unwrap() {
        if case["passed"] == true {
            continue;
        }
        let name = case["name"].as_str().unwrap();
        let bench: BenchTiming = serde_json::from_value(case["bench"].clone())
            .unwrap_or_else(|e| panic!("a real-time case has its bench timing ({e}): {case}"));
        let [from, to] = bench.monotonic_s;
        let ecu = ecu_gaps
            .iter()
            .filter(|(at, _)| (from..=to).contains(at))
            .map(|(_, ms)| *ms)
            .fold(0.0, f64::max);
        let plant = bench.plant.as_ref().map_or(0.0, |p| p.stalls.longest_ms());
        let driver = bench.driver.stalls.longest_ms();
        let longest = ecu.max(plant).max(driver);
        for check in case["checks"].as_array().unwrap() {
            if check["passed"] == true {
                continue;
            }
            let what = format!(
                "{name}: {} = {}, limit {}; longest stalls: the ECU's loop {ecu:.1} ms, the \
                 plant's {plant:.1} ms, the driver's {driver:.1} ms",
                check["metric"], check["measured"], check["limit"]
            );
            if longest > SLACK_MS {
                explained.push(what);
            } else {
                unexplained.push(what);
            }
        }
        if let Some(why) = case["incomplete"].as_str() {
            unexplained.push(format!("{name}: incomplete: {why}"));
        }
    }
    for e in &explained {
        println!("failed, explained by a stall over {SLACK_MS} ms measured in the run: {e}");
    }
    assert!(
        unexplained.is_empty(),
        "failed checks no stall measured in the run explains:\n{}",
        unexplained.join("\n")
    );
    explained
}
