//! `bus check` passed profiles that cannot work: a counter on the checksum's byte, a counter on a
//! data signal, a multiplexor mapped as an output (its pages then never sent), a profile with no
//! mappings, and a period that is not a whole number of ticks (0.0015 s shown as "2ms" and sent
//! every 2 ms). The first three are now errors naming the key; the last two are warnings, and a
//! period shows as it is.

use std::path::PathBuf;
use std::process::{Command, Output};

fn repo_file(rel: &str) -> String {
    super::common::repo().join(rel).display().to_string()
}

/// The shipped profile with `from` replaced by `to`, its DBC by absolute path.
fn shipped_with(from: &str, to: &str) -> String {
    let shipped = std::fs::read_to_string(repo_file("hil-config/bus/rollplant.toml")).unwrap();
    let dbc = "dbc = \"../../dbc/rollplant.dbc\"";
    assert!(shipped.contains(dbc) && shipped.contains(from), "{from}");
    shipped
        .replace(
            dbc,
            &format!("dbc = \"{}\"", repo_file("dbc/rollplant.dbc")),
        )
        .replacen(from, to, 1)
}

/// A profile on tests/dbc/codec-features.dbc with `body`.
fn on_codec_features(body: &str) -> String {
    format!(
        "dbc = \"{}\"\n{body}",
        repo_file("tests/dbc/codec-features.dbc")
    )
}

fn check(name: &str, profile: &str) -> Output {
    let path: PathBuf = std::env::temp_dir().join(format!(
        "rollplant-regress-bus-{name}-{}.toml",
        std::process::id()
    ));
    std::fs::write(&path, profile).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .args(["bus", "check"])
        .arg(&path)
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&path);
    out
}

fn refused(name: &str, profile: &str, key: &str, why: &str) {
    let out = check(name, profile);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{name}: accepted");
    assert!(err.contains(key) && err.contains(why), "{name}: {err}");
}

#[test]
fn a_counter_on_the_checksum_byte_is_refused() {
    let e2e = "[e2e.\"STEER_CMD\"]\nprofile = \"crc8_sae_j1850\"\ncounter = \"Counter\"";
    let bad = "[e2e.\"STEER_CMD\"]\nprofile = \"crc8_sae_j1850\"\ncounter = \"Checksum\"";
    refused(
        "counter-on-crc",
        &shipped_with(e2e, bad),
        "e2e.\"STEER_CMD\".counter",
        "overlaps the checksum",
    );
}

#[test]
fn a_counter_on_a_data_signal_is_refused() {
    let e2e = "[e2e.\"STEER_CMD\"]\nprofile = \"crc8_sae_j1850\"\ncounter = \"Counter\"";
    let bad = "[e2e.\"STEER_CMD\"]\nprofile = \"crc8_sae_j1850\"\ncounter = \"RoadWheelAngle\"";
    refused(
        "counter-on-data",
        &shipped_with(e2e, bad),
        "inputs.road_wheel_angle_deg",
        "shares bits with the counter",
    );
}

#[test]
fn a_multiplexor_mapped_as_an_output_is_refused() {
    let body = "[outputs.roll_angle_deg]\nsignal = \"MUX_SIMPLE.Page\"\n\
                [messages.MUX_SIMPLE]\nperiod_s = 0.01\n";
    refused(
        "mux-out",
        &on_codec_features(body),
        "outputs.roll_angle_deg",
        "is the multiplexor of MUX_SIMPLE",
    );
}

#[test]
fn an_empty_profile_and_a_fractional_period_are_warned_about() {
    let out = check("empty", &on_codec_features(""));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    assert!(text.contains("maps no quantity"), "{text}");

    let body = "[outputs.roll_angle_deg]\nsignal = \"FD_STD_12.A\"\n\
                [messages.FD_STD_12]\nperiod_s = 0.0015\n";
    let out = check("period", &on_codec_features(body));
    let text = String::from_utf8_lossy(&out.stdout);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{text}{err}");
    assert!(
        text.contains("1.5ms") && text.contains("not a whole number of milliseconds"),
        "{text}"
    );
}
