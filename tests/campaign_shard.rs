//! Shards (`rollplant test --shard K/N`, `--shard env`) and `rollplant test merge` on the sweep
//! (hil-config/tests/sweep.toml: 424 cases, each active variant measured against its passive
//! one): three shards merged give the unsharded run's JSON and JUnit (wall times apart), with
//! any `--jobs`; every variant is in one shard, beside the variant it is measured against, and
//! the slices balance; a missing, duplicated or foreign shard is an error naming it.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::{json_of, rollplant};
use rollplant::bus::BusProfile;
use rollplant::campaign::Case;
use rollplant::campaign::shard::{ENV_VARS, Shard, groups, slice};
use rollplant::campaign::suite::load_suite;
use serde_json::Value;

const SWEEP: &str = "hil-config/tests/sweep.toml";

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rollplant-shard-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `rollplant args...` with none of `--shard env`'s variables but `env`.
fn rollplant_env(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_rollplant"));
    c.current_dir(common::repo()).args(args);
    for v in ENV_VARS {
        c.env_remove(v);
    }
    c.envs(env.iter().copied()).output().unwrap()
}

fn status(out: &Output) -> Option<i32> {
    out.status.code()
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// `v` without its wall times (`wall_s`, at any depth): they differ run to run.
fn without_wall_times(mut v: Value) -> Value {
    fn strip(v: &mut Value) {
        match v {
            Value::Object(m) => {
                m.remove("wall_s");
                m.values_mut().for_each(strip);
            }
            Value::Array(a) => a.iter_mut().for_each(strip),
            _ => {}
        }
    }
    strip(&mut v);
    v
}

/// JUnit XML without its times (`time="..."`, `timestamp="..."`).
fn without_times(xml: &str) -> String {
    let mut out = String::with_capacity(xml.len());
    let mut rest = xml;
    loop {
        let next = [" time=\"", " timestamp=\""]
            .iter()
            .filter_map(|a| rest.find(a).map(|k| (k, a.len())))
            .min();
        let Some((k, n)) = next else { break };
        out += &rest[..k];
        let after = &rest[k + n..];
        rest = &after[after.find('"').expect("a closing quote") + 1..];
    }
    out + rest
}

/// Runs shard K/3 of the sweep for each K in `shards` at once (as CI's jobs would), each
/// `test SWEEP --lockstep --shard K/3 --json extra...` writing its JSON to `dir/shard-K.json`;
/// the outputs.
fn run_shards(dir: &Path, shards: &[usize], extra: &[&str]) -> Vec<Output> {
    std::thread::scope(|s| {
        let runs: Vec<_> = shards
            .iter()
            .map(|&k| {
                s.spawn(move || {
                    let spec = format!("{k}/3");
                    let mut args = vec!["test", SWEEP, "--lockstep", "--shard", &spec, "--json"];
                    args.extend_from_slice(extra);
                    let out = rollplant(&args);
                    std::fs::write(dir.join(format!("shard-{k}.json")), &out.stdout).unwrap();
                    out
                })
            })
            .collect();
        runs.into_iter().map(|r| r.join().unwrap()).collect()
    })
}

fn names(v: &Value) -> Vec<String> {
    v["cases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap().to_owned())
        .collect()
}

#[test]
fn three_shards_merged_are_the_unsharded_run_on_any_number_of_jobs() {
    let dir = scratch("merge");
    let shards = dir.join("shards");
    std::fs::create_dir_all(&shards).unwrap();
    let whole_xml = dir.join("whole.xml");
    let whole = rollplant(&[
        "test",
        SWEEP,
        "--lockstep",
        "--jobs",
        "2",
        "--json",
        "--junit",
        path(&whole_xml),
    ]);
    assert_eq!(status(&whole), Some(0), "{}", stderr(&whole));
    let whole = json_of(&whole);
    assert_eq!(whole["cases"].as_array().unwrap().len(), 424);
    assert!(whole["shard"].is_null());

    for (k, out) in [1, 2, 3]
        .into_iter()
        .zip(run_shards(&shards, &[1, 2, 3], &["--jobs", "1"]))
    {
        assert_eq!(status(&out), Some(0), "shard {k}/3: {}", stderr(&out));
    }
    let shard = |k: usize| -> Value {
        serde_json::from_slice(&std::fs::read(shards.join(format!("shard-{k}.json"))).unwrap())
            .unwrap()
    };
    // Each shard says which it is, and of what.
    for k in 1..=3 {
        let s = shard(k);
        assert_eq!(s["shard"]["index"], k);
        assert_eq!(s["shard"]["total"], 3);
        assert_eq!(s["identity"], whole["identity"], "shard {k}");
        assert_eq!(
            s["shard"]["positions"].as_array().unwrap().len(),
            s["cases"].as_array().unwrap().len()
        );
    }
    assert_eq!(whole["identity"]["cases"], 424);
    assert_eq!(whole["identity"]["version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(
        whole["identity"]["suite_sha256"].as_str().unwrap().len(),
        64
    );

    // Every variant in exactly one shard; the slices within 2x of the mean.
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    for k in 1..=3 {
        let n = names(&shard(k));
        let mean = 424.0 / 3.0;
        assert!(
            (n.len() as f64) > mean / 2.0 && (n.len() as f64) < mean * 2.0,
            "shard {k}/3 has {} cases, the mean {mean:.1}",
            n.len()
        );
        for name in n {
            *seen.entry(name).or_default() += 1;
        }
    }
    let mut want = names(&whole);
    want.sort();
    assert_eq!(seen.keys().cloned().collect::<Vec<_>>(), want);
    assert!(seen.values().all(|&n| n == 1), "a case in two shards");

    // The same shard with --jobs 2: the same report.
    let again = dir.join("jobs2");
    std::fs::create_dir_all(&again).unwrap();
    let out = &run_shards(&again, &[2], &["--jobs", "2"])[0];
    assert_eq!(status(out), Some(0), "{}", stderr(out));
    assert_eq!(
        without_wall_times(json_of(out)),
        without_wall_times(shard(2)),
        "shard 2/3 with --jobs 2 and --jobs 1"
    );

    // Merged: the unsharded JSON and JUnit, wall times apart; an HTML report of every case.
    let merged_xml = dir.join("merged.xml");
    let html = dir.join("report");
    let merged = rollplant(&[
        "test",
        "merge",
        path(&shards),
        "--json",
        "--junit",
        path(&merged_xml),
        "--report",
        path(&html),
    ]);
    assert_eq!(status(&merged), Some(0), "{}", stderr(&merged));
    let merged = json_of(&merged);
    assert_eq!(
        without_wall_times(merged),
        without_wall_times(whole.clone())
    );
    let (a, b) = (
        std::fs::read_to_string(&whole_xml).unwrap(),
        std::fs::read_to_string(&merged_xml).unwrap(),
    );
    assert_eq!(without_times(&b), without_times(&a));
    assert!(a.contains(" time=\""), "the times are stripped, not absent");
    let index = std::fs::read_to_string(html.join("index.html")).unwrap();
    for name in names(&whole) {
        let shown = name.replace('&', "&amp;");
        assert!(index.contains(&shown), "{name} not in the merged report");
    }
    assert!(index.contains("424 passed, 0 failed"), "the totals");

    // The text of a merge: the totals, the varied cases.
    let text = rollplant(&["test", "merge", path(&shards)]);
    assert_eq!(status(&text), Some(0));
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(text.contains("424 passed, 0 failed"), "{text}");
    assert!(
        text.contains("VARIED fig5-mc-active: 200 of 200 variants passed"),
        "{text}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn every_variant_is_in_one_shard_beside_the_variant_it_is_measured_against() {
    let suite = load_suite(
        &common::repo().join(SWEEP),
        &BusProfile::embedded().unwrap(),
        0.001,
    )
    .unwrap();
    let all: Vec<&Case> = suite.cases.iter().collect();
    let group = groups(&suite);
    let index = |name: &str| suite.cases.iter().position(|c| c.name == name).unwrap();
    // The sweep's groups: each active variant with its passive one, 212 pairs.
    assert_eq!(
        group
            .iter()
            .collect::<std::collections::BTreeSet<_>>()
            .len(),
        212
    );
    for total in [2, 3, 7, 50] {
        let mut shard_of = vec![0; all.len()];
        let mut sizes = Vec::new();
        for k in 1..=total {
            let (owned, positions) = slice(&suite, &all, Shard { index: k, total });
            sizes.push(owned.len());
            for p in positions {
                assert_eq!(shard_of[p], 0, "{} twice", suite.cases[p].name);
                shard_of[p] = k;
            }
        }
        assert!(shard_of.iter().all(|&k| k > 0), "every case in a shard");
        for (k, c) in suite.cases.iter().enumerate() {
            if let Some(passive) = c.name.strip_prefix("fig5-grid-active") {
                let p = index(&format!("fig5-grid-passive{passive}"));
                assert_eq!(
                    shard_of[k], shard_of[p],
                    "{} and its passive variant",
                    c.name
                );
            }
            if let Some(n) = c.name.strip_prefix("fig5-mc-active") {
                let p = index(&format!("fig5-mc-passive{n}"));
                assert_eq!(
                    shard_of[k], shard_of[p],
                    "{} and its passive variant",
                    c.name
                );
            }
        }
        let mean = all.len() as f64 / total as f64;
        for (k, &n) in sizes.iter().enumerate() {
            assert!(
                n > 0 && (n as f64) > mean / 2.0 && (n as f64) < mean * 2.0,
                "{total} shards: shard {} has {n} cases, the mean {mean:.1}: {sizes:?}",
                k + 1
            );
        }
    }
}

#[test]
fn shard_env_reads_the_ci_engines_variables() {
    let only = ["test", SWEEP, "--lockstep", "--only", "fig5-grid", "--json"];
    let with = |extra: &[&str], env: &[(&str, &str)]| {
        let mut args = only.to_vec();
        args.extend_from_slice(extra);
        rollplant_env(&args, env)
    };
    let given = with(&["--shard", "2/3"], &[]);
    assert_eq!(status(&given), Some(0), "{}", stderr(&given));
    let given = without_wall_times(json_of(&given));
    assert!(!names(&given).is_empty());
    for env in [
        &[("ROLLPLANT_SHARD", "2/3")][..],
        &[("CI_NODE_INDEX", "2"), ("CI_NODE_TOTAL", "3")][..],
        &[("JOB_COMPLETION_INDEX", "1"), ("ROLLPLANT_SHARDS", "3")][..],
    ] {
        let out = with(&["--shard", "env"], env);
        assert_eq!(status(&out), Some(0), "{env:?}: {}", stderr(&out));
        assert_eq!(without_wall_times(json_of(&out)), given, "{env:?}");
    }
    for (env, why) in [
        (&[][..], "none of ROLLPLANT_SHARD"),
        (
            &[
                ("ROLLPLANT_SHARD", "1/3"),
                ("CI_NODE_INDEX", "2"),
                ("CI_NODE_TOTAL", "3"),
            ][..],
            "disagree",
        ),
        (
            &[("JOB_COMPLETION_INDEX", "3"), ("ROLLPLANT_SHARDS", "3")][..],
            "JOB_COMPLETION_INDEX=3 ROLLPLANT_SHARDS=3",
        ),
        (&[("CI_NODE_INDEX", "1")][..], "without CI_NODE_TOTAL"),
    ] {
        let out = with(&["--shard", "env"], env);
        assert_eq!(status(&out), Some(2), "{env:?}");
        assert!(stderr(&out).contains(why), "{env:?}: {}", stderr(&out));
    }
    let out = with(&["--shard", "4/3"], &[]);
    assert_eq!(status(&out), Some(2));
    assert!(stderr(&out).contains("K is 1 to 3"), "{}", stderr(&out));
}

#[test]
fn a_missing_duplicated_or_foreign_shard_is_an_error_naming_it() {
    let dir = scratch("refused");
    let run = |k: usize, only: &str, ecu: &str| -> Vec<u8> {
        let spec = format!("{k}/3");
        let out = rollplant(&[
            "test",
            SWEEP,
            "--lockstep",
            "--only",
            only,
            "--ecu",
            ecu,
            "--shard",
            &spec,
            "--json",
        ]);
        assert!(matches!(status(&out), Some(0 | 1)), "{}", stderr(&out));
        out.stdout
    };
    let put = |sub: &str, k: usize, json: &[u8]| {
        let d = dir.join(sub);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join(format!("shard-{k}.json")), json).unwrap();
    };
    let shards: Vec<Vec<u8>> = (1..=3).map(|k| run(k, "fig5-grid", "silent")).collect();
    for (k, s) in shards.iter().enumerate() {
        put("all", k + 1, s);
    }
    let merge = |args: &[&str]| {
        let mut a = vec!["test", "merge"];
        a.extend_from_slice(args);
        rollplant(&a)
    };
    let sub = |s: &str| dir.join(s).to_str().unwrap().to_owned();

    // Against the silent ECU the active variants fail: exit status 1, as the unsharded run's.
    let merged = merge(&[&sub("all"), "--json"]);
    let whole = rollplant(&[
        "test",
        SWEEP,
        "--lockstep",
        "--only",
        "fig5-grid",
        "--ecu",
        "silent",
        "--json",
    ]);
    assert_eq!(status(&whole), Some(1));
    assert_eq!(status(&merged), Some(1), "{}", stderr(&merged));
    assert_eq!(
        without_wall_times(json_of(&merged)),
        without_wall_times(json_of(&whole))
    );
    assert!(json_of(&whole)["failed"].as_u64().unwrap() > 0);

    // Shard 2 missing.
    put("missing", 1, &shards[0]);
    put("missing", 3, &shards[2]);
    let out = merge(&[&sub("missing")]);
    assert_eq!(status(&out), Some(2));
    assert!(
        stderr(&out).contains("shard 2/3 missing"),
        "{}",
        stderr(&out)
    );

    // Shard 2 twice (its file given again).
    let twice = dir.join("all/shard-2.json");
    let out = merge(&[&sub("all"), path(&twice)]);
    assert_eq!(status(&out), Some(2));
    assert!(
        stderr(&out).contains("shard 2/3 is there twice") && stderr(&out).contains("shard-2.json"),
        "{}",
        stderr(&out)
    );

    // A shard of another case list (another --only).
    put("foreign", 1, &shards[0]);
    put("foreign", 2, &shards[1]);
    put("foreign", 3, &run(3, "fig5-grid-active", "silent"));
    let out = merge(&[&sub("foreign")]);
    assert_eq!(status(&out), Some(2));
    assert!(
        stderr(&out).contains("shard-3.json (shard 3/3): case list"),
        "{}",
        stderr(&out)
    );

    // A shard against another ECU.
    put("other-ecu", 1, &shards[0]);
    put("other-ecu", 2, &shards[1]);
    put("other-ecu", 3, &run(3, "fig5-grid", "builtin-pid"));
    let out = merge(&[&sub("other-ecu")]);
    assert_eq!(status(&out), Some(2));
    assert!(
        stderr(&out).contains("ECU BuiltinPid differs"),
        "{}",
        stderr(&out)
    );

    // A shard of another car (a vehicle file given to it alone).
    let other_car = rollplant(&[
        "test",
        SWEEP,
        "--lockstep",
        "--only",
        "fig5-grid",
        "--ecu",
        "silent",
        "--vehicle",
        "hil-config/vehicle.toml",
        "--shard",
        "3/3",
        "--json",
    ]);
    assert!(
        matches!(status(&other_car), Some(0 | 1)),
        "{}",
        stderr(&other_car)
    );
    put("other-car", 1, &shards[0]);
    put("other-car", 2, &shards[1]);
    put("other-car", 3, &other_car.stdout);
    let out = merge(&[&sub("other-car")]);
    assert_eq!(status(&out), Some(2));
    assert!(
        stderr(&out).contains("shard-3.json (shard 3/3): set-up (the plant config, vehicle"),
        "{}",
        stderr(&out)
    );

    // Not a shard's report, not a report at all.
    put("unsharded", 1, &whole.stdout);
    let out = merge(&[&sub("unsharded")]);
    assert_eq!(status(&out), Some(2));
    assert!(
        stderr(&out).contains("not a shard's report"),
        "{}",
        stderr(&out)
    );
    put("garbage", 1, b"{\"suite\": 1}");
    let out = merge(&[&sub("garbage")]);
    assert_eq!(status(&out), Some(2));
    assert!(
        stderr(&out).contains("shard-1.json: not the JSON of `rollplant test --shard K/N --json`"),
        "{}",
        stderr(&out)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_shipped_suite_is_seven_groups_and_three_shards_hold_them() {
    let suite = load_suite(
        &common::repo().join("hil-config/tests/active-bar.toml"),
        &BusProfile::embedded().unwrap(),
        0.001,
    )
    .unwrap();
    let group = groups(&suite);
    let mut sizes: BTreeMap<usize, usize> = BTreeMap::new();
    for g in &group {
        *sizes.entry(*g).or_default() += 1;
    }
    assert_eq!(sizes.len(), 7, "{sizes:?}");
    let biggest = sizes.iter().max_by_key(|(_, n)| **n).unwrap();
    assert_eq!(suite.cases[*biggest.0].name, "fig5-75-passive");
    assert_eq!(*biggest.1, 7);
    let all: Vec<&Case> = suite.cases.iter().collect();
    let mut seen = 0;
    for k in 1..=3 {
        let (owned, _) = slice(&suite, &all, Shard { index: k, total: 3 });
        assert!(!owned.is_empty(), "shard {k}/3 of active-bar.toml is empty");
        seen += owned.len();
    }
    assert_eq!(seen, 17);
}
