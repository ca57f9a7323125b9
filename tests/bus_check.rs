//! `rollplant bus check`: the shipped profiles load and print their maps; broken ones fail with
//! the file, the key and the reason, and nothing panics.

mod common;

use std::process::Command;

fn check(profile: &std::path::Path) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .args(["bus", "check"])
        .arg(profile)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn the_shipped_profiles_check() {
    for (name, line) in [
        ("rollplant.toml", "in  road_wheel_angle_deg       STEER_CMD"),
        (
            "hyundai-2015-ccan.toml",
            "out roll_angle_deg             ESP11",
        ),
        ("vw-mlb.toml", "e2e LWI_01: autosar_p2"),
        (
            "ford-pscm.toml",
            "restbus: 232 messages for the nodes not at the bench",
        ),
    ] {
        let (ok, out, err) = check(&common::repo().join("hil-config/bus").join(name));
        assert!(ok, "{name}: {err}");
        assert!(out.contains(line), "{name}:\n{out}");
    }
}

#[test]
fn broken_profiles_fail_naming_file_key_and_reason() {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("bus-check");
    std::fs::create_dir_all(&dir).unwrap();
    let dbc = common::repo().join("dbc/rollplant.dbc");
    std::fs::write(
        dir.join("broken.dbc"),
        "BO_ 256 X: 8 A\n SG_ S : 0|8@1+ (1,0) [0|1 \"\" A\n",
    )
    .unwrap();
    let cases = [
        (
            "no-dbc.toml",
            "dbc = \"missing.dbc\"\n".to_owned(),
            "`dbc = \"missing.dbc\"`: cannot read",
        ),
        (
            "bad-dbc.toml",
            "dbc = \"broken.dbc\"\n".to_owned(),
            "DBC does not parse",
        ),
        (
            "no-signal.toml",
            format!("dbc = {dbc:?}\n[inputs.road_wheel_angle_deg]\nsignal = \"STEER_CMD.Angle\"\n"),
            "`inputs.road_wheel_angle_deg.signal`: DBC message STEER_CMD has no signal Angle",
        ),
        (
            "e2e-without-signals.toml",
            format!(
                "dbc = {dbc:?}\n[outputs.speed_kmh]\nsignal = \"MOTION.Speed\"\n\
                 [e2e.MOTION]\nprofile = \"crc8_sae_j1850\"\ncounter = \"Counter\"\nchecksum = \"Checksum\"\n"
            ),
            "`e2e.\"MOTION\".counter`: DBC message MOTION has no signal Counter",
        ),
        (
            "unknown-key.toml",
            format!("dbc = {dbc:?}\n[outputs.speed_kmh]\nsignal = \"MOTION.Speed\"\nscale = 2\n"),
            "`outputs.speed_kmh`: unknown field `scale`",
        ),
    ];
    for (name, text, says) in cases {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        let (ok, _, err) = check(&path);
        assert!(!ok, "{name} passed");
        assert!(err.contains(says), "{name}: {err}");
        assert!(
            err.contains(name) || err.contains(".dbc"),
            "{name}: names the file: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
}
