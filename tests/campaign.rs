//! `rollplant test`: the shipped suites against the ECUs rollplant plays, in lockstep, and in
//! real time against the example python-can ECU (examples/ecu/active_bar.py) over udp_multicast.
//! - The built-in PID passes every case of hil-config/tests/active-bar.toml; the JUnit file
//!   parses with junitparser with the right counts; the HTML report has its table, a plot and a
//!   candump log per case.
//! - An ECU that sends nothing fails every active case, each with its failing metric named; the
//!   weak PID (no fail-safe on a lost ROLL_STATE) fails the ROLL_STATE-dropped case and passes
//!   the nominal ones. Exit status 1 both times.
//! - Lockstep runs give identical metrics run to run.
//! - Bad suite files are clear errors naming file, key and reason (exit status 2).
//! - The HTML report renders in a headless Chromium (a screenshot).
//! - In real time, the python-can ECU passes the shipped suite, and the metrics stay within the
//!   documented tolerances of the lockstep run.
//! - Against a plant in another process (`--plant external`, faults by FAULT_CTRL, metrics from
//!   the bus) the built-in PID passes the suite within the same tolerances; a plant started
//!   without `--allow-fault-injection` leaves a fault case incomplete, naming the flag.

mod common;

use common::report::assert_report_links_its_files;
use common::{json_of, rollplant};

use rollplant::campaign::BenchTiming;
use rollplant::rt::{LoopTiming, Stall, Stalls};
use std::path::{Path, PathBuf};
use std::process::Command;

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rollplant-campaign-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

const SUITE: &str = "hil-config/tests/active-bar.toml";

fn verdicts(v: &serde_json::Value) -> Vec<(String, bool)> {
    v["cases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            (
                c["name"].as_str().unwrap().to_owned(),
                c["passed"].as_bool().unwrap(),
            )
        })
        .collect()
}

#[test]
fn the_builtin_pid_passes_the_shipped_suite_with_junit_and_html_reports() {
    let dir = scratch("pass");
    let report = dir.join("report");
    // Inside the report's folder, which does not exist yet: the index links it.
    let junit = report.join("junit.xml");
    let out = rollplant(&[
        "test",
        SUITE,
        "--lockstep",
        "--ecu",
        "builtin-pid",
        "--junit",
        junit.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    println!("{text}");
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("17 passed, 0 failed;"), "{text}");

    // A standard JUnit parser reads the counts.
    let check = r#"
import sys
from junitparser import JUnitXml
xml = JUnitXml.fromfile(sys.argv[1])
suites = list(xml)
assert len(suites) == 1, suites
s = suites[0]
print(s.name, s.tests, s.failures, s.errors, s.skipped)
cases = list(s)
assert s.tests == 17 and s.failures == 0 and s.errors == 0, (s.tests, s.failures)
assert len(cases) == 17 and all(c.is_passed for c in cases)
assert all(c.system_out and "ok" in c.system_out for c in cases)
"#;
    let py = Command::new(common::python())
        .args(["-c", check, junit.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        py.status.success(),
        "{}",
        String::from_utf8_lossy(&py.stderr)
    );
    println!("junitparser: {}", String::from_utf8_lossy(&py.stdout));

    let index = std::fs::read_to_string(report.join("index.html")).unwrap();
    assert!(index.contains("<table id=\"cases\">"));
    assert!(index.contains("17 passed, 0 failed</b>"));
    for case in ["fig5-75-active", "roll-state-dropped", "steering-lost"] {
        assert!(
            index.contains(&format!("<img src=\"{case}.svg\"")),
            "{case}"
        );
        let svg = std::fs::read_to_string(report.join(format!("{case}.svg"))).unwrap();
        assert!(
            svg.contains("roll angle") && svg.contains("<polyline"),
            "{case}"
        );
        let log = std::fs::read_to_string(report.join(format!("{case}.log"))).unwrap();
        let records = rollplant::can::candump::read_log(log.as_bytes()).unwrap();
        assert!(records.len() > 3000, "{case}: {} frames", records.len());
    }
    // The fault window is shaded in the plot of a fault case (a filled rectangle).
    let svg = std::fs::read_to_string(report.join("roll-state-dropped.svg")).unwrap();
    assert!(svg.contains("<rect"), "no shaded fault window");

    // The index links every file of the report, and only those; the bus logs name the
    // in-process virtual bus each case ran on, not vcan0.
    let links = assert_report_links_its_files(&report);
    assert!(links.contains("roll-state-dropped.log"), "{links:?}");
    assert!(links.contains("junit.xml"), "{links:?}");
    for case in ["fig5-75-active", "roll-state-dropped"] {
        let buses = candump_channels(&report.join(format!("{case}.log")));
        assert_eq!(buses.len(), 1, "{case}: {buses:?}");
        let bus = buses.iter().next().unwrap();
        assert!(bus.starts_with("campaign-"), "{case}: {bus}");
    }

    // The windowed limit of the bar torque, `max_bar_torque_nm [1.08, 1.2] s <= 300`, is a line
    // at +-300 N m over 1.08-1.2 s: it ends where the shaded fault window (1.0-1.2 s) of its
    // panel ends, and is 0.12 / 0.2 of that window's width.
    let plot = common::run_json(
        "html_report.py",
        &[
            "limits",
            report.join("roll-state-dropped.svg").to_str().unwrap(),
        ],
        &serde_json::Value::Null,
    );
    let limits = plot["limits"].as_array().unwrap();
    let titles: Vec<&str> = limits
        .iter()
        .map(|l| l["title"].as_str().unwrap())
        .collect();
    println!("limit lines of roll-state-dropped: {titles:?}");
    let torque: Vec<&serde_json::Value> = limits
        .iter()
        .filter(|l| {
            let t = l["title"].as_str().unwrap();
            t.starts_with("max_bar_torque_nm [1.08, 1.2] s <= 300")
                || t.starts_with("-(max_bar_torque_nm [1.08, 1.2] s <= 300")
        })
        .collect();
    assert_eq!(torque.len(), 2, "the line at +300 and at -300: {titles:?}");
    let mut ys = Vec::new();
    for line in torque {
        assert_eq!(
            (line["from_s"].as_f64(), line["to_s"].as_f64()),
            (Some(1.08), Some(1.2))
        );
        let points = line["points"].as_array().unwrap();
        let xy = |k: usize| {
            (
                points[k][0].as_f64().unwrap(),
                points[k][1].as_f64().unwrap(),
            )
        };
        let ((x0, y), (x1, y1)) = (xy(0), xy(points.len() - 1));
        assert_eq!(y, y1, "horizontal: {line}");
        ys.push(y);
        let band = plot["rects"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| {
                let f = |k: &str| r[k].as_f64().unwrap();
                let (x, y, w, h) = (f("x"), f("y"), f("width"), f("height"));
                (
                    x.min(x + w),
                    y.min(y + h),
                    w.abs(),
                    h.abs(),
                    r["fill"].clone(),
                )
            })
            .find(|&(x, top, w, h, ref fill)| {
                *fill == "#FFB450" && (top..=top + h).contains(&y) && x <= x0 && x1 <= x + w + 1.0
            })
            .unwrap_or_else(|| panic!("no fault window around the torque limit {line}"));
        let (bx, _, bw, _, _) = band;
        println!(
            "torque limit x {x0}..{x1} px, fault window {bx}..{} px",
            bx + bw
        );
        assert!(
            (x1 - (bx + bw)).abs() <= 1.5,
            "ends at 1.2 s with the window"
        );
        let ratio = (x1 - x0) / bw;
        assert!(
            (ratio - 0.6).abs() < 0.05,
            "covers 0.12 s of the window's 0.2 s: {ratio}"
        );
    }
    assert!(ys[0] != ys[1], "+300 and -300 are different lines: {ys:?}");
}

/// The buses a candump log's lines name, as python-can's `can.CanutilsLogReader` reads them.
fn candump_channels(log: &Path) -> std::collections::BTreeSet<String> {
    let frames = common::run_json(
        "candump_python_can.py",
        &["read", log.to_str().unwrap()],
        &serde_json::Value::Null,
    );
    let frames = frames.as_array().unwrap();
    assert!(
        frames.len() > 100,
        "{}: {} frames",
        log.display(),
        frames.len()
    );
    frames
        .iter()
        .map(|f| match &f["channel"] {
            serde_json::Value::String(s) => s.clone(),
            other => other.to_string(),
        })
        .collect()
}

/// A real-time campaign over udp_multicast with the ECU a process of its own (`rollplant ecu
/// --role controller`): the report's index links every file the campaign wrote into its
/// directory (the plant's CSV and candump log per case, the plot, the bus log, the ECU's output
/// and the DBC it was given), and the candump logs name the multicast group the cases ran on.
#[test]
fn a_real_time_report_links_every_file_it_wrote_and_its_logs_name_the_bus() {
    if !common::netns::enter(
        "a_real_time_report_links_every_file_it_wrote_and_its_logs_name_the_bus",
    ) {
        return;
    }
    const GROUP: &str = "239.74.163.12";
    let dir = scratch("links");
    let no_rt = "--no-fifo --no-mlock --no-affinity --no-dma-latency";
    let ecu = format!(
        "{} ecu --role controller --interface udp_multicast --channel {GROUP} {no_rt}",
        env!("CARGO_BIN_EXE_rollplant")
    );
    let mut args = vec![
        "test",
        "hil-config/tests/smoke.toml",
        "--interface",
        "udp_multicast",
        "--channel",
        GROUP,
        "--ecu-cmd",
        &ecu,
        "--report",
        dir.to_str().unwrap(),
        "--json",
    ];
    args.extend(no_rt.split(' '));
    let out = rollplant(&args);
    let v = json_of(&out);
    print_checks(&v);
    assert!(
        matches!(out.status.code(), Some(0 | 1)),
        "the suite ran: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let linked = assert_report_links_its_files(&dir);
    for case in ["fig5-75-passive", "fig5-75-active-roll-dropped"] {
        for file in ["svg", "log", "plant.csv", "plant.log"] {
            let name = format!("{case}.{file}");
            assert!(linked.contains(&name), "{name}: {linked:?}");
        }
        for log in ["log", "plant.log"] {
            let buses = candump_channels(&dir.join(format!("{case}.{log}")));
            assert_eq!(
                buses.into_iter().collect::<Vec<_>>(),
                [GROUP],
                "{case}.{log}"
            );
        }
    }
    assert!(
        linked.contains("ecu-output.txt") && linked.contains("rollplant.dbc"),
        "{linked:?}"
    );
}

#[test]
fn a_silent_ecu_fails_every_active_case_with_the_metric_named() {
    let out = rollplant(&["test", SUITE, "--lockstep", "--ecu", "silent", "--json"]);
    assert_eq!(out.status.code(), Some(1));
    let v = json_of(&out);
    for c in v["cases"].as_array().unwrap() {
        let name = c["name"].as_str().unwrap();
        let passed = c["passed"].as_bool().unwrap();
        assert_eq!(passed, name.ends_with("passive"), "{name}");
        if !passed {
            let failing: Vec<&str> = c["checks"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|k| !k["passed"].as_bool().unwrap())
                .map(|k| k["metric"].as_str().unwrap())
                .collect();
            println!("{name}: fails {failing:?}");
            assert!(!failing.is_empty(), "{name}");
        }
    }
}

#[test]
fn the_weak_ecu_fails_the_lost_roll_state_case_and_passes_the_nominal_ones() {
    let out = rollplant(&["test", SUITE, "--lockstep", "--ecu", "weak-pid", "--json"]);
    assert_eq!(out.status.code(), Some(1));
    let v = json_of(&out);
    for (name, passed) in verdicts(&v) {
        let expected = name != "roll-state-dropped";
        assert_eq!(passed, expected, "{name}");
    }
    let dropped = v["cases"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["name"] == "roll-state-dropped")
        .unwrap();
    let failed: Vec<String> = dropped["checks"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|k| !k["passed"].as_bool().unwrap())
        .map(|k| format!("{} = {}", k["metric"], k["measured"]))
        .collect();
    println!("weak ECU, roll-state-dropped: {failed:?}");
    assert!(failed[0].contains("max_bar_torque_nm"), "{failed:?}");
}

#[test]
fn lockstep_campaigns_are_identical_run_to_run() {
    let metrics = || {
        let v = json_of(&rollplant(&["test", SUITE, "--lockstep", "--json"]));
        v["cases"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c["checks"].to_string())
            .collect::<Vec<_>>()
    };
    assert_eq!(metrics(), metrics());
}

fn bad_suite(name: &str, text: &str) -> String {
    let dir = scratch(name);
    let path = dir.join("suite.toml");
    std::fs::write(&path, text).unwrap();
    let out = rollplant(&["test", path.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2), "{name}");
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(err.contains(&path.display().to_string()), "{err}");
    err
}

const CASE: &str = "name = \"s\"\n[[case]]\nname = \"a\"\nmaneuver = \"paper-fig5\"\nbar = \"active\"\nduration_s = 2.0\n";

#[test]
fn bad_suites_name_file_key_and_reason() {
    let err = bad_suite(
        "metric",
        &format!("{CASE}[[case.expect]]\nmetric = \"max_rol_deg\"\nmax = 1\n"),
    );
    assert!(
        err.contains("case[0].expect[0].metric") && err.contains("not a metric"),
        "{err}"
    );
    let err = bad_suite(
        "relative",
        &format!(
            "{CASE}[[case.expect]]\nmetric = \"max_roll_deg\"\nbelow_case = \"nope\"\nby_percent = 10\n"
        ),
    );
    assert!(
        err.contains("below_case") && err.contains("`nope` is not a case"),
        "{err}"
    );
    let err = bad_suite(
        "window",
        &format!("{CASE}[[case.fault]]\nkind = \"bus_off\"\nfrom_s = 1.5\nto_s = 2.5\n"),
    );
    assert!(
        err.contains("case[0].fault[0].from_s") && err.contains("not inside the run"),
        "{err}"
    );
    let err = bad_suite(
        "message",
        &format!(
            "{CASE}[[case.fault]]\nkind = \"drop\"\nmessage = \"STEER_CMD\"\nfrom_s = 0.5\nto_s = 1\n"
        ),
    );
    assert!(err.contains("not a message the plant sends"), "{err}");
    // A field missing in the second case: the case and the line of its table.
    let err = bad_suite(
        "missing",
        &format!("{CASE}\n[[case]]\nname = \"b\"\nbar = \"passive\"\n"),
    );
    assert!(
        err.contains("`case[1], line 8`") && err.contains("missing field `maneuver`"),
        "{err}"
    );
    let err = bad_suite("key", &format!("{CASE}colour = \"red\"\n"));
    assert!(err.contains("colour"), "{err}");
    assert!(Path::new(SUITE).is_relative());
}

#[test]
fn the_python_ecu_passes_the_suite_in_real_time_over_udp_multicast() {
    if !common::netns::enter("the_python_ecu_passes_the_suite_in_real_time_over_udp_multicast") {
        return;
    }
    let dir = scratch("python");
    let ecu = format!("{} examples/ecu/active_bar.py", common::python().display());
    let out = rollplant(&[
        "test",
        SUITE,
        "--interface",
        "udp_multicast",
        "--channel",
        "239.74.163.2",
        "--ecu-cmd",
        &ecu,
        "--no-fifo",
        "--no-mlock",
        "--no-affinity",
        "--no-dma-latency",
        "--report",
        dir.to_str().unwrap(),
        "--json",
    ]);
    let v = json_of(&out);
    let ecu_output = v["ecu_output"].as_str().unwrap_or("");
    println!("ECU output:\n{ecu_output}");
    print_checks(&v);
    assert!(
        ecu_output.contains("ABAR_CMD sent"),
        "the ECU stopped cleanly: {ecu_output}"
    );
    let gaps = ecu_send_gaps(ecu_output);
    let failed = assert_failures_explained(&v, Some(&gaps), None);
    let status = if failed.is_empty() { 0 } else { 1 };
    assert_eq!(
        out.status.code(),
        Some(status),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Against the lockstep run of the built-in PID (the same law): the real-time metrics stay
    // within the tolerances the README documents.
    assert_max_roll_as_in_lockstep(&v, "in real time", Some(&gaps), None);
}

/// The stalls measured in a real-time case that may explain its failures: of the sender of
/// STEER_CMD (the driver's send gaps), of the sender of ABAR_CMD (the driver's send gaps for the
/// built-in ECU, else the ECU process's within the case's span on CLOCK_MONOTONIC, as
/// examples/ecu/active_bar.py lists them), and of the plant (in-process: the case's; another
/// process: its whole run's, which cannot be placed in a case). A send gap is the loop's wake-up
/// gap plus how late within its tick the send went out: what the plant saw.
struct CaseStalls {
    steer_sender: Stalls,
    abar_sender: Stalls,
    plant: Stalls,
    plant_reanchors: u64,
}

impl CaseStalls {
    fn of(
        case: &serde_json::Value,
        ecu_gaps: Option<&[(f64, f64)]>,
        external_plant: Option<&serde_json::Value>,
    ) -> Self {
        let bench: BenchTiming = serde_json::from_value(case["bench"].clone())
            .unwrap_or_else(|e| panic!("a real-time case has its bench timing ({e}): {case}"));
        let [from, to] = bench.monotonic_s;
        let sent = |message: &str| common::explain::send_gaps_of(&bench.driver_send_gaps, message);
        let abar_sender = match ecu_gaps {
            None => sent("ABAR_CMD"),
            Some(gaps) => {
                let longest: Vec<Stall> = gaps
                    .iter()
                    .filter(|(at, _)| (from..=to).contains(at))
                    .map(|&(end_s, gap_ms)| Stall { end_s, gap_ms })
                    .collect();
                Stalls {
                    count: longest.len() as u64,
                    longest,
                }
            }
        };
        let plant: LoopTiming = match external_plant {
            Some(summary) => serde_json::from_value(summary.clone()).unwrap(),
            None => bench.plant.expect("the in-process plant's timing"),
        };
        Self {
            steer_sender: sent("STEER_CMD"),
            abar_sender,
            plant: plant.stalls,
            plant_reanchors: plant.reanchors,
        }
    }

    /// CounterJumps the senders' stalls explain.
    fn counter_jumps(&self) -> u64 {
        common::explain::counter_jumps_explained(&self.steer_sender, &self.abar_sender)
    }

    /// CommandTimeouts they explain (STEER_CMD's 50 ms, ABAR_CMD's 250 ms, 1 ms less).
    fn command_timeouts(&self) -> u64 {
        self.steer_timeouts() + self.abar_timeouts()
    }

    fn steer_timeouts(&self) -> u64 {
        self.steer_sender.longer_than(0.049)
    }

    fn abar_timeouts(&self) -> u64 {
        self.abar_sender.longer_than(0.249)
    }

    /// Whether the CommandTimeouts of `case` are explained: each message's (in-process, the
    /// plant counts them per message) no more than its sender's stalls beyond its timeout; from
    /// the bus (which does not say which message timed out), either sender's.
    fn explains_timeouts(&self, case: &serde_json::Value) -> bool {
        let timeouts: Vec<(String, u64)> =
            serde_json::from_value(case["timeouts"].clone()).unwrap();
        if timeouts.is_empty() {
            return self.command_timeouts() > 0;
        }
        timeouts.iter().all(|(message, n)| match message.as_str() {
            "STEER_CMD" => *n <= self.steer_timeouts(),
            "ABAR_CMD" => *n <= self.abar_timeouts(),
            _ => *n == 0,
        })
    }

    /// The longest stall on the ECU's control path, ms: either sender's, or the plant's
    /// (ROLL_STATE late).
    fn longest_on_control_path(&self) -> f64 {
        [&self.steer_sender, &self.abar_sender, &self.plant]
            .map(Stalls::longest_ms)
            .into_iter()
            .fold(0.0, f64::max)
    }

    /// Why a failed `check` of `case` is not explained by the stalls, if it is not: a rejection
    /// count or a rejection fault bit (CounterJump only, as many as the senders' stalls explain),
    /// an excluded fault bit (CounterJump, CommandTimeout, RealTimeViolation, each explained by
    /// its stall); a physical metric only when the control path of the case, or of the case it
    /// is measured against (`referenced_stall_ms`, its longest stall), stalled for more than the
    /// PID's 20 ms fail-safe.
    fn unexplained(
        &self,
        case: &serde_json::Value,
        check: &serde_json::Value,
        referenced_stall_ms: f64,
    ) -> Option<String> {
        let metric = check["metric"].as_str().unwrap();
        let rejected: Vec<(String, u64)> =
            serde_json::from_value(case["rejected"].clone()).unwrap();
        let faults: Vec<String> = serde_json::from_value(case["faults_seen"].clone()).unwrap();
        let jumps = self.counter_jumps();
        let explains = |fault: &str| match fault {
            "CounterJump" => jumps > 0,
            "CommandTimeout" => self.explains_timeouts(case),
            "RealTimeViolation" => self.plant_reanchors > 0,
            _ => false,
        };
        let ok = match metric {
            "rejected_frames" | "rejected_counter_jump" => match check["measured"].as_f64() {
                // Counted (the plant in-process): CounterJumps only, no more than explained.
                Some(n) => {
                    let of = |kind: &str| {
                        rejected
                            .iter()
                            .filter(|(k, _)| k == kind)
                            .map(|(_, n)| n)
                            .sum::<u64>()
                    };
                    let all: u64 = rejected.iter().map(|(_, n)| n).sum();
                    all == of("CounterJump") && n as u64 <= jumps
                }
                // From the bus: the rejection bits that came up. CounterJump only, explained.
                None => {
                    let kinds = [
                        "UnknownId",
                        "Flood",
                        "BadDlc",
                        "BadChecksum",
                        "CounterJump",
                        "CounterFrozen",
                        "OutOfRange",
                    ];
                    faults
                        .iter()
                        .filter(|f| kinds.contains(&f.as_str()))
                        .all(|f| f == "CounterJump")
                        && jumps > 0
                }
            },
            "plant_faults" => {
                let limit = check["limit"].as_str().unwrap();
                let listed = |how: &str| -> Vec<&str> {
                    limit
                        .split(" and ")
                        .filter_map(|p| p.strip_prefix(how))
                        .flat_map(|p| p.split('|'))
                        .collect()
                };
                // The included faults were all raised (a missing one is never a stall's), and
                // each excluded one that was is explained by its stall.
                listed("includes ")
                    .iter()
                    .all(|f| faults.iter().any(|g| g == f))
                    && faults
                        .iter()
                        .filter(|f| listed("excludes ").contains(&f.as_str()))
                        .all(|f| explains(f))
            }
            // A physical metric: only when the ECU controlled late by more than its fail-safe's
            // 20 ms, in one stall on the control path of this case or of the case it is
            // measured against (as `assert_max_roll_as_in_lockstep` does not compare those).
            _ => referenced_stall_ms.max(self.longest_on_control_path()) > 20.0,
        };
        (!ok).then(|| {
            format!(
                "{metric} = {} ({}), limit {}; timeouts {}; the stalls explain {jumps} \
                 CounterJumps, {} CommandTimeouts of STEER_CMD and {} of ABAR_CMD, {} \
                 re-anchorings; longest stalls: STEER_CMD's sender {:.1} ms, ABAR_CMD's {:.1} ms, \
                 the plant's {:.1} ms",
                check["measured"],
                check["not_measured"],
                check["limit"],
                case["timeouts"],
                self.steer_timeouts(),
                self.abar_timeouts(),
                self.plant_reanchors,
                self.steer_sender.longest_ms(),
                self.abar_sender.longest_ms(),
                self.plant.longest_ms()
            )
        })
    }
}

/// A real-time campaign's verdicts on a shared machine: every case passed, or every check that
/// failed is one the stalls measured in the same run explain (see [`CaseStalls`]). Fails naming
/// each case, check, measured value, limit, and why it was not measured when it was not, with
/// the stalls. Returns the failed checks that were explained.
fn assert_failures_explained(
    v: &serde_json::Value,
    ecu_gaps: Option<&[(f64, f64)]>,
    external_plant: Option<&serde_json::Value>,
) -> Vec<String> {
    let mut unexplained = Vec::new();
    let mut explained = Vec::new();
    for case in v["cases"].as_array().unwrap() {
        // A case that was not run (a road case against a plant in another process) has no
        // verdict to explain: its callers check which cases those are.
        if case["passed"] == true || case["not_run"].is_string() {
            continue;
        }
        let name = case["name"].as_str().unwrap();
        let stalls = CaseStalls::of(case, ecu_gaps, external_plant);
        // The longest control-path stall of the cases a check names (`against X`, `% of X (`).
        let referenced = |check: &serde_json::Value| {
            let text = format!("{} {}", check["metric"], check["limit"]);
            v["cases"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|c| {
                    let n = c["name"].as_str().unwrap();
                    text.contains(&format!("against {n}")) || text.contains(&format!("of {n} ("))
                })
                .map(|c| CaseStalls::of(c, ecu_gaps, external_plant).longest_on_control_path())
                .fold(0.0, f64::max)
        };
        if let Some(why) = case["incomplete"].as_str() {
            unexplained.push(format!("{name}: incomplete: {why}"));
        }
        for check in case["checks"].as_array().unwrap() {
            if check["passed"] == true {
                continue;
            }
            match stalls.unexplained(case, check, referenced(check)) {
                Some(why) => unexplained.push(format!("{name}: {why}")),
                None => explained.push(format!("{name}: {}", check["metric"])),
            }
        }
    }
    for e in &explained {
        println!("failed, explained by a stall measured in the run: {e}");
    }
    assert!(
        unexplained.is_empty(),
        "{} failed checks no stall measured in the run explains:\n{}",
        unexplained.len(),
        unexplained.join("\n")
    );
    explained
}

/// The send gaps examples/ecu/active_bar.py printed: `(ended at, CLOCK_MONOTONIC s; ms)`.
fn ecu_send_gaps(ecu_output: &str) -> Vec<(f64, f64)> {
    ecu_output
        .lines()
        .filter_map(|l| {
            let rest = l.strip_prefix("active_bar.py: send gap ")?;
            let (ms, rest) = rest.split_once(" ms ending at CLOCK_MONOTONIC ")?;
            let at = rest.strip_suffix(" s")?;
            Some((at.parse().ok()?, ms.parse().ok()?))
        })
        .collect()
}

/// Prints every check of every case, failed or not, with what was measured and why not.
fn print_checks(v: &serde_json::Value) {
    for c in v["cases"].as_array().unwrap() {
        for k in c["checks"].as_array().unwrap() {
            println!(
                "{} {}: {} = {}{} ({})",
                if k["passed"].as_bool().unwrap() {
                    "ok  "
                } else {
                    "FAIL"
                },
                c["name"],
                k["metric"],
                k["measured"],
                k["not_measured"]
                    .as_str()
                    .map(|w| format!(" [not measured: {w}]"))
                    .unwrap_or_default(),
                k["limit"]
            );
        }
        if c["passed"] != true {
            println!("     bench: {}", c["bench"]);
        }
    }
}

/// The max roll of the passive and active fig5 cases in `v` is the lockstep run's within the
/// documented tolerances: RollAngle's 0.005 deg steps, plus the PID's timing for the active ones.
/// A case whose control path stalled for more than 20 ms in the run (the driver's loop, the ECU
/// process, the plant: the PID's fail-safe waits 20 ms for ROLL_STATE) controlled late by that
/// stall; it is printed and not compared.
fn assert_max_roll_as_in_lockstep(
    v: &serde_json::Value,
    how: &str,
    ecu_gaps: Option<&[(f64, f64)]>,
    external_plant: Option<&serde_json::Value>,
) {
    let lockstep = json_of(&rollplant(&["test", SUITE, "--lockstep", "--json"]));
    let find = |v: &'_ serde_json::Value, case: &str| -> serde_json::Value {
        v["cases"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["name"] == case)
            .cloned()
            .unwrap()
    };
    let max_roll = |c: &serde_json::Value| {
        c["checks"]
            .as_array()
            .unwrap()
            .iter()
            .find(|k| k["metric"] == "max_roll_deg")
            .map(|k| k["measured"].as_f64().unwrap())
            .unwrap()
    };
    for case in ["fig5-75-passive", "fig5-60-active", "fig5-75-active"] {
        let c = find(v, case);
        let (rt, ls) = (max_roll(&c), max_roll(&find(&lockstep, case)));
        let stall = CaseStalls::of(&c, ecu_gaps, external_plant).longest_on_control_path();
        println!(
            "{case}: max roll {rt:.3} deg {how}, {ls:.3} deg in lockstep; longest stall on the \
             control path {stall:.1} ms"
        );
        if case.ends_with("active") && stall > 20.0 {
            println!("{case}: not compared: controlled {stall:.1} ms late in one stall");
            continue;
        }
        let tolerance = if case.ends_with("passive") {
            0.01
        } else {
            0.15
        };
        assert!((rt - ls).abs() <= tolerance, "{case}: {rt} vs {ls} deg");
    }
}

/// The HTML report opens in a headless Chromium and renders its table and plots: the screenshot
/// is a 1280x2400 PNG of far more than a blank page or the table alone. Measured once: a page
/// with only a heading 14.7 kB, this report without its images 76 kB, with them 463 kB.
#[test]
fn the_html_report_renders_in_headless_chromium() {
    let dir = scratch("chromium");
    let out = rollplant(&[
        "test",
        "hil-config/tests/smoke.toml",
        "--lockstep",
        "--report",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0));
    let png = dir.join("index.png");
    let shot = Command::new("chromium")
        .args([
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--window-size=1280,2400",
        ])
        .arg(format!("--screenshot={}", png.display()))
        .arg(format!("file://{}", dir.join("index.html").display()))
        .output()
        .unwrap_or_else(|e| {
            panic!("cannot run chromium ({e}): scripts/install-deps.sh --test installs it")
        });
    assert!(
        shot.status.success(),
        "{}",
        String::from_utf8_lossy(&shot.stderr)
    );
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    let be = |k: usize| u32::from_be_bytes(bytes[k..k + 4].try_into().unwrap());
    assert_eq!((be(16), be(20)), (1280, 2400), "width and height in IHDR");
    println!("screenshot {}: {} bytes", png.display(), bytes.len());
    assert!(
        bytes.len() > 200_000,
        "{} bytes: the page looks empty",
        bytes.len()
    );
}

/// `--plant external`: the suite against a `rollplant run` in another process, the faults sent
/// as FAULT_CTRL and the metrics read from the bus. With `--allow-fault-injection` the built-in
/// PID passes every case and the max roll matches lockstep within the real-time tolerances;
/// without it, a fault case is incomplete, naming the flag.
#[test]
fn the_suite_runs_against_a_plant_in_another_process() {
    if !common::netns::enter("the_suite_runs_against_a_plant_in_another_process") {
        return;
    }
    const GROUP: &str = "239.74.163.11";
    let no_rt = [
        "--no-fifo",
        "--no-mlock",
        "--no-affinity",
        "--no-dma-latency",
    ];
    let start_plant = |allow: bool| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_rollplant"));
        c.current_dir(common::repo())
            .args([
                "run",
                "--interface",
                "udp_multicast",
                "--channel",
                GROUP,
                "--json",
            ])
            .args(no_rt)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped());
        if allow {
            c.arg("--allow-fault-injection");
        }
        let p = c.spawn().expect("start rollplant run");
        std::thread::sleep(std::time::Duration::from_millis(300));
        p
    };
    let test = |only: Option<&str>| {
        let mut args = vec![
            "test",
            SUITE,
            "--plant",
            "external",
            "--interface",
            "udp_multicast",
            "--channel",
            GROUP,
            "--json",
        ];
        args.extend(no_rt);
        if let Some(o) = only {
            args.extend(["--only", o]);
        }
        rollplant(&args)
    };

    let plant = start_plant(true);
    let out = test(None);
    let plant = common::stop_like_ctrl_c(plant);
    let v = json_of(&out);
    print_checks(&v);
    let summary: serde_json::Value = serde_json::from_slice(&plant.stdout).unwrap();
    println!(
        "the plant's loop: {} stalls over 2 periods, longest {:.1} ms, {} re-anchorings",
        summary["stalls"]["count"],
        common::explain::stalls_of(&summary).longest_ms(),
        summary["reanchors"]
    );
    let failed = assert_failures_explained(&v, None, Some(&summary));
    assert_eq!(
        out.status.code(),
        Some(if failed.is_empty() { 0 } else { 1 }),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The cases on a road are not run, each saying why (the plant drives on its own road).
    let not_run: Vec<&str> = v["cases"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["not_run"].is_string())
        .map(|c| {
            let why = c["not_run"].as_str().unwrap();
            assert!(
                why.contains("drives on the road it was started with"),
                "{why}"
            );
            c["name"].as_str().unwrap()
        })
        .collect();
    let suite: toml::Value = toml::from_str(
        &std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(SUITE)).unwrap(),
    )
    .unwrap();
    let on_roads: Vec<&str> = suite["case"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c.get("road").is_some())
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        not_run, on_roads,
        "the road cases and only they are not run"
    );
    assert_eq!(v["not_run"], on_roads.len());
    // Per case run every slot cleared, then two frames per fault (five fault cases, one each).
    let cases = v["cases"].as_array().unwrap().len() - not_run.len();
    assert_eq!(summary["fault_ctrl"]["applied"], 8 * cases as u64 + 2 * 5);
    assert_eq!(summary["fault_ctrl"]["invalid"], 0);

    assert_max_roll_as_in_lockstep(&v, "from the bus", None, Some(&summary));

    let plant = start_plant(false);
    let out = test(Some("roll-angle-biased"));
    let plant = common::stop_like_ctrl_c(plant);
    let v = json_of(&out);
    assert_eq!(out.status.code(), Some(1));
    let case = &v["cases"][0];
    assert_eq!(case["name"], "roll-angle-biased");
    assert!(
        case["incomplete"]
            .as_str()
            .unwrap_or("")
            .contains("--allow-fault-injection"),
        "{case}"
    );
    let summary: serde_json::Value = serde_json::from_slice(&plant.stdout).unwrap();
    // Every slot cleared per case run (the case it is measured against runs too), and its
    // fault's two frames: all refused.
    let refused = summary["fault_ctrl"]["refused"].as_u64().unwrap();
    assert!(
        refused >= 8 + 2 && (refused - 2).is_multiple_of(8),
        "{refused} refused"
    );
    assert_eq!(summary["fault_ctrl"]["applied"], 0);
}

/// A real-time campaign watched live: a Foxglove viewer connected before the suite gets the
/// first case's /vehicle/state at 100 Hz (the server closes at the case's end; a viewer
/// reconnects), and `--mcap FILE` leaves one MCAP per case.
#[test]
fn a_real_time_campaign_is_served_to_foxglove_and_recorded_per_case() {
    let dir = scratch("live");
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let addr = format!("127.0.0.1:{port}");
    let mut viewer = Command::new(common::python())
        .arg(common::repo().join("tests/python/foxglove_client.py"))
        .args([&format!("ws://{addr}"), "30", "/vehicle/state=1"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn the python viewer");
    let mut stderr = std::io::BufReader::new(viewer.stderr.take().unwrap());
    let mut line = String::new();
    std::io::BufRead::read_line(&mut stderr, &mut line).unwrap();
    assert_eq!(line.trim(), "ready", "the viewer did not start");
    let mcap = dir.join("run.mcap");
    let out = rollplant(&[
        "test",
        "hil-config/tests/smoke.toml",
        "--foxglove",
        &addr,
        "--mcap",
        mcap.to_str().unwrap(),
        "--no-fifo",
        "--no-mlock",
        "--no-affinity",
        "--no-dma-latency",
        "--json",
    ]);
    let v = json_of(&out);
    print_checks(&v);
    let failed = assert_failures_explained(&v, None, None);
    assert_eq!(
        out.status.code(),
        Some(if failed.is_empty() { 0 } else { 1 }),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let seen = viewer.wait_with_output().unwrap();
    let v: serde_json::Value = serde_json::from_slice(&seen.stdout).expect("viewer JSON");
    let states = v["messages"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|m| m[0] == 1)
        .count();
    println!("the viewer got {states} /vehicle/state messages of the first case");
    // 100 Hz over the 2.5 s case (plus the driver's reset phase before it).
    assert!(states >= 240, "{states} /vehicle/state messages");
    for case in ["fig5-75-passive", "fig5-75-active-roll-dropped"] {
        let file = dir.join(format!("run-{case}.mcap"));
        let bytes = std::fs::read(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        assert!(
            bytes.starts_with(b"\x89MCAP0\r\n"),
            "{} is no MCAP",
            file.display()
        );
        assert!(
            bytes.len() > 100_000,
            "{}: {} bytes",
            file.display(),
            bytes.len()
        );
    }
}

/// A stall of the bench itself is measured and told apart from the ECU's failure: the whole
/// `rollplant test` process (driver, built-in ECU and plant) is stopped with SIGSTOP for 80 ms
/// every 400 ms of a real-time case that excludes CommandTimeout. The case fails on it, the
/// case's `bench` timing shows send gaps at least as long as the SIGSTOPs, and the failure
/// is one those stalls explain; the same failures with no stall measured stay unexplained.
#[test]
fn a_stall_of_the_bench_is_measured_and_explains_the_failure_it_caused() {
    let dir = scratch("stall");
    let suite = dir.join("stall.toml");
    std::fs::write(
        &suite,
        "name = \"stall\"\n\n[[case]]\nname = \"fig5-75-passive\"\nmaneuver = \"paper-fig5\"\n\
         speed_kmh = 75\nbar = \"passive\"\nduration_s = 2.5\n[[case.expect]]\n\
         metric = \"plant_faults\"\nexcludes = [\"CommandTimeout\"]\n[[case.expect]]\n\
         metric = \"max_roll_deg\"\nmax = 1.0\n",
    )
    .unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .current_dir(common::repo())
        .args(["test", suite.to_str().unwrap(), "--json"])
        .args([
            "--no-fifo",
            "--no-mlock",
            "--no-affinity",
            "--no-dma-latency",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id() as libc::pid_t;
    let mut stops = 0;
    let start = std::time::Instant::now();
    // The case: the driver's listening and reset phases, then 2.5 s of model time.
    while start.elapsed() < std::time::Duration::from_millis(3500) {
        std::thread::sleep(std::time::Duration::from_millis(400));
        // SAFETY: kill(2) on the pid of a child we started and have not reaped.
        unsafe { libc::kill(pid, libc::SIGSTOP) };
        std::thread::sleep(std::time::Duration::from_millis(80));
        // SAFETY: as above.
        unsafe { libc::kill(pid, libc::SIGCONT) };
        stops += 1;
    }
    let out = child.wait_with_output().unwrap();
    let v = json_of(&out);
    print_checks(&v);
    assert_eq!(out.status.code(), Some(1), "the case failed");
    let case = &v["cases"][0];
    let stalls = CaseStalls::of(case, None, None);
    println!(
        "{stops} SIGSTOPs of 80 ms; the driver's STEER_CMD sends measured {} gaps, longest {:.1} ms",
        stalls.steer_sender.count,
        stalls.steer_sender.longest_ms()
    );
    assert!(
        stalls.steer_sender.longer_than(0.079) >= 2,
        "the driver's sends measured the SIGSTOPs: {:?}",
        stalls.steer_sender
    );
    let timeout = &case["checks"][0];
    assert_eq!(timeout["passed"], false, "{timeout}");
    assert_eq!(stalls.unexplained(case, timeout, 0.0), None, "{timeout}");
    // A physical metric is explained only by a stall on the control path longer than 20 ms:
    // the SIGSTOPs' 80 ms here. With no stall measured, both failures stay unexplained.
    let roll = &case["checks"][1];
    assert_eq!(roll["passed"], false);
    assert_eq!(stalls.unexplained(case, roll, 0.0), None, "{roll}");
    let calm = CaseStalls {
        steer_sender: Stalls::default(),
        abar_sender: Stalls::default(),
        plant: Stalls::default(),
        plant_reanchors: 0,
    };
    let why = calm
        .unexplained(case, roll, 0.0)
        .expect("no stall: the failed max roll stays unexplained");
    assert!(
        why.contains("max_roll_deg") && why.contains("limit"),
        "{why}"
    );
    assert!(
        calm.unexplained(case, timeout, 0.0).is_some(),
        "nor the timeout"
    );
}
