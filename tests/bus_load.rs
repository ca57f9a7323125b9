//! The bus load `bus check --bitrate` computes from a profile's periods against the load of the
//! frames a 10 s run really sent (the candump log of `simulate --candump`, each frame at its
//! worst-case length): the plant's outputs on the default bus and on vw-mlb, and the outputs
//! with the 232-message restbus of ford-pscm, within 2 %.

use std::path::Path;
use std::process::Command;

use rollplant::bus::BusProfile;
use rollplant::can::bus_load::{Bitrate, log_load};
use rollplant::can::candump::read_log;

const RATE: Bitrate = Bitrate {
    nominal_bps: 500_000.0,
    data_bps: Some(2_000_000.0),
};

fn logged_load(profile: Option<&str>, name: &str) -> f64 {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"));
    let log = dir.join(format!("bus-load-{name}.log"));
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_rollplant"));
    cmd.args([
        "simulate",
        "--maneuver",
        "paper-fig5",
        "--duration",
        "10",
        "--candump",
    ])
    .arg(&log);
    if let Some(p) = profile {
        cmd.args(["--bus", p]);
    }
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let records = read_log(std::io::BufReader::new(std::fs::File::open(&log).unwrap())).unwrap();
    log_load(records.iter().map(|r| &r.frame), 10.0, &RATE)
}

#[test]
fn the_computed_load_of_the_outputs_is_what_a_run_puts_on_the_bus() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    for (name, file) in [
        ("rollplant", None),
        ("vw-mlb", Some(repo.join("hil-config/bus/vw-mlb.toml"))),
        (
            "ford-pscm",
            Some(repo.join("hil-config/bus/ford-pscm.toml")),
        ),
    ] {
        let profile = BusProfile::load(file.as_deref()).unwrap();
        let computed: f64 = profile
            .loads(&RATE)
            .iter()
            .filter(|l| l.dir == "out" || l.dir == "rest")
            .map(|l| l.load)
            .sum();
        let logged = logged_load(file.as_deref().and_then(Path::to_str), name);
        println!(
            "{name}: the outputs' worst-case load at 500 kbit/s (2 Mbit/s data) {:.3} % computed, \
             {:.3} % in the 10 s log",
            computed * 100.0,
            logged * 100.0
        );
        assert!(computed > 0.0);
        assert!(
            (logged / computed - 1.0).abs() <= 0.02,
            "{name}: computed {computed}, logged {logged}"
        );
    }
}

#[test]
fn bus_check_prints_the_load_and_refuses_a_rate_out_of_range() {
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_rollplant"))
            .args(args)
            .output()
            .unwrap()
    };
    let ok = run(&[
        "bus",
        "check",
        "hil-config/bus/rollplant.toml",
        "--bitrate",
        "500000",
    ]);
    let text = String::from_utf8_lossy(&ok.stdout);
    assert!(ok.status.success(), "{text}");
    assert!(text.contains("bus load at 500 kbit/s"), "{text}");
    assert!(
        text.lines()
            .any(|l| l.starts_with("out  ROLL_STATE") && l.contains("%")),
        "{text}"
    );
    assert!(text.contains("total "), "{text}");
    let bad = run(&[
        "bus",
        "check",
        "hil-config/bus/rollplant.toml",
        "--bitrate",
        "5",
    ]);
    assert!(!bad.status.success());
    let why = String::from_utf8_lossy(&bad.stderr);
    assert!(why.contains("--bitrate 5 bit/s is outside"), "{why}");
}
