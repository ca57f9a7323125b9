//! A suite case with no expectation counted as a pass: it checks nothing, whatever the car did.
//! It is now an error naming the case; `expect = []` runs a case unchecked on purpose.

use std::process::Command;

fn test_suite(name: &str, text: &str) -> std::process::Output {
    let path = std::env::temp_dir().join(format!(
        "rollplant-regress-{name}-{}.toml",
        std::process::id()
    ));
    std::fs::write(&path, text).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .current_dir(super::common::repo())
        .args(["test", "--lockstep"])
        .arg(&path)
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&path);
    out
}

const CASE: &str = r#"name = "unchecked"
[[case]]
name = "nothing-checked"
maneuver = "paper-fig5"
speed_kmh = 60
bar = "passive"
duration_s = 0.5
"#;

#[test]
fn a_case_without_expectations_is_an_error_naming_it() {
    let out = test_suite("no-expect", CASE);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("`case[0]`") && err.contains("has no [[case.expect]]"),
        "{err}"
    );
}

#[test]
fn an_explicitly_unchecked_case_runs() {
    let out = test_suite("expect-empty", &format!("{CASE}expect = []\n"));
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
