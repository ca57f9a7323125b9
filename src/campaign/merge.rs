//! Merging shards' reports (`rollplant test merge`): the shards of one campaign
//! ([`super::shard`]) checked against each other and put back together as the report one
//! unsharded run gives, apart from wall times.
//!
//! Refused, each naming the report and the shard: a report that is not a shard's, shards of
//! another suite, case list, rollplant version, ECU, mode or shard count than the first one's,
//! a shard twice, a shard missing, a case in two shards or in none.

use std::collections::HashMap;

use super::CampaignReport;
use super::metrics::Value;
use super::shard::names_sha256;

/// Shards that cannot be merged, and why (naming the report and the shard).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct MergeError(pub String);

/// A campaign report read back from its JSON (`rollplant test --json`). JSON has no infinity:
/// a metric that never happened (`first_abar_cmd_s` with no ABAR_CMD, `rolled_over_at_s`
/// without a rollover) is written as `"measured": null` with no `not_measured`, and read back
/// as the infinity it was, so the merged report says `none` where the shard's did.
pub fn read_report(json: &str) -> Result<CampaignReport, serde_json::Error> {
    let mut report: CampaignReport = serde_json::from_str(json)?;
    for check in report.cases.iter_mut().flat_map(|c| c.checks.iter_mut()) {
        if check.measured.is_none() && check.not_measured.is_none() {
            check.measured = Some(Value::Number(f64::INFINITY));
        }
    }
    Ok(report)
}

/// The shards' `reports` (each with the name of where it came from, for the errors) merged into
/// one: the cases in suite order, the counts and the varied cases' summaries recomputed, the
/// simulated seconds summed, the wall time the longest shard's (they ran at once), the ECU
/// processes' output joined shard by shard. The merged report has no `shard`; its `identity` is
/// the shards'.
pub fn merge(reports: Vec<(String, CampaignReport)>) -> Result<CampaignReport, MergeError> {
    let err = |s: String| Err(MergeError(s));
    if reports.is_empty() {
        return err("no shard reports to merge".into());
    }
    for (from, r) in &reports {
        if r.shard.is_none() {
            return err(format!(
                "{from}: not a shard's report (it has no `shard`: the campaign ran without \
                 --shard)"
            ));
        }
    }
    let mut reports = reports;
    reports.sort_by_key(|(_, r)| r.shard.as_ref().map(|s| s.index));
    let (first_from, first) = &reports[0];
    let total = first.shard.as_ref().map_or(0, |s| s.total);
    for (from, r) in &reports[1..] {
        let shard = r.shard.as_ref().map_or(0, |s| s.index);
        let differs = |what: &str, a: &str, b: &str| {
            MergeError(format!(
                "{from} (shard {shard}/{}): {what} {b} differs from {first_from}'s {a}: not the \
                 same campaign",
                r.shard.as_ref().map_or(0, |s| s.total)
            ))
        };
        let (a, b) = (&first.identity, &r.identity);
        if first.suite != r.suite || a.suite_sha256 != b.suite_sha256 {
            return Err(differs(
                "suite",
                &format!("{} (sha256 {})", first.suite, a.suite_sha256),
                &format!("{} (sha256 {})", r.suite, b.suite_sha256),
            ));
        }
        if a.cases_sha256 != b.cases_sha256 || a.cases != b.cases {
            return Err(differs(
                "case list (another --only?)",
                &format!("{} cases, sha256 {}", a.cases, a.cases_sha256),
                &format!("{} cases, sha256 {}", b.cases, b.cases_sha256),
            ));
        }
        if a.version != b.version {
            return Err(differs("rollplant version", &a.version, &b.version));
        }
        if a.setup_sha256 != b.setup_sha256 {
            return Err(differs(
                "set-up (the plant config, vehicle, bus profile, DBC or roads; sha256)",
                &a.setup_sha256,
                &b.setup_sha256,
            ));
        }
        if first.ecu != r.ecu {
            return Err(differs("ECU", &first.ecu, &r.ecu));
        }
        if first.mode != r.mode {
            return Err(differs("mode", &first.mode, &r.mode));
        }
        let t = r.shard.as_ref().map_or(0, |s| s.total);
        if t != total {
            return Err(differs("shard count", &total.to_string(), &t.to_string()));
        }
    }
    // Every shard 1..=N exactly once.
    let mut by_index: HashMap<usize, &str> = HashMap::new();
    for (from, r) in &reports {
        let index = r.shard.as_ref().map_or(0, |s| s.index);
        if index == 0 || index > total {
            return err(format!("{from}: shard {index}/{total} is not 1 to {total}"));
        }
        if let Some(other) = by_index.insert(index, from) {
            return err(format!(
                "shard {index}/{total} is there twice: {other} and {from}"
            ));
        }
    }
    let missing: Vec<String> = (1..=total)
        .filter(|k| !by_index.contains_key(k))
        .map(|k| format!("{k}/{total}"))
        .collect();
    if !missing.is_empty() {
        return err(format!(
            "shard{} {} missing (merged: {})",
            if missing.len() == 1 { "" } else { "s" },
            missing.join(", "),
            reports
                .iter()
                .map(|(from, r)| format!("{} from {from}", r.shard.as_ref().map_or(0, |s| s.index)))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    // Every case exactly once, at its place.
    let cases_total = first.identity.cases;
    let mut place: Vec<Option<(usize, &str)>> = vec![None; cases_total];
    for (from, r) in &reports {
        let info = r.shard.as_ref().expect("checked above");
        if info.positions.len() != r.cases.len() {
            return err(format!(
                "{from} (shard {}/{total}): {} cases but {} positions",
                info.index,
                r.cases.len(),
                info.positions.len()
            ));
        }
        for (c, &p) in r.cases.iter().zip(&info.positions) {
            let Some(slot) = place.get_mut(p) else {
                return err(format!(
                    "{from} (shard {}/{total}): case {} at position {p} of a campaign of \
                     {cases_total}",
                    info.index, c.name
                ));
            };
            if let Some((other, _)) = slot {
                return err(format!(
                    "case {} is in shard {other}/{total} and in shard {}/{total} ({from})",
                    c.name, info.index
                ));
            }
            *slot = Some((info.index, from));
        }
    }
    if let Some(p) = place.iter().position(Option::is_none) {
        let n = place.iter().filter(|s| s.is_none()).count();
        return err(format!(
            "{n} of the campaign's {cases_total} cases are in no shard (the first: number {} in \
             suite order)",
            p + 1
        ));
    }
    let (suite, file, ecu, mode, identity) = (
        first.suite.clone(),
        first.file.clone(),
        first.ecu.clone(),
        first.mode.clone(),
        first.identity.clone(),
    );
    let mut cases: Vec<(usize, super::CaseResult)> = Vec::with_capacity(cases_total);
    let mut simulated_s = 0.0;
    let mut wall_s: f64 = 0.0;
    let mut ecu_output: Vec<String> = Vec::new();
    for (_, r) in reports {
        let info = r.shard.expect("checked above");
        simulated_s += r.simulated_s;
        wall_s = wall_s.max(r.wall_s);
        if let Some(out) = r.ecu_output {
            ecu_output.push(format!("--- shard {}/{total} ---\n{out}", info.index));
        }
        cases.extend(info.positions.into_iter().zip(r.cases));
    }
    cases.sort_by_key(|(p, _)| *p);
    let cases: Vec<super::CaseResult> = cases.into_iter().map(|(_, c)| c).collect();
    if names_sha256(cases.iter().map(|c| c.name.as_str())) != identity.cases_sha256 {
        return err(format!(
            "the merged cases are not the campaign's: their names' sha256 differs from {}",
            identity.cases_sha256
        ));
    }
    let passed = cases.iter().filter(|c| c.passed).count();
    let not_run = cases.iter().filter(|c| c.not_run.is_some()).count();
    Ok(CampaignReport {
        suite,
        file,
        ecu,
        mode,
        identity,
        ecu_output: (!ecu_output.is_empty()).then(|| ecu_output.join("\n")),
        failed: cases.len() - passed - not_run,
        passed,
        not_run,
        simulated_s,
        wall_s,
        varied: super::vary::summarize(&cases),
        cases,
        shard: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::campaign::shard::{ShardInfo, SuiteIdentity};
    use crate::campaign::{CaseResult, Check};

    const NAMES: [&str; 5] = ["a", "b", "c", "d", "e"];

    fn case(name: &str) -> CaseResult {
        let passed = name != "d";
        CaseResult {
            name: name.into(),
            passed,
            not_run: None,
            incomplete: None,
            checks: vec![Check {
                metric: "first_abar_cmd_s".into(),
                name: "first_abar_cmd_s".into(),
                window_s: None,
                against: None,
                measured: Some(Value::Number(if passed { 0.1 } else { f64::INFINITY })),
                not_measured: None,
                limit: "<= 1".into(),
                min: None,
                max: Some(1.0),
                passed,
            }],
            faults_seen: Vec::new(),
            rejected: Vec::new(),
            timeouts: Vec::new(),
            bench: None,
            faults: Vec::new(),
            duration_s: 1.0,
            wall_s: 0.01,
            variant: None,
            run: None,
        }
    }

    /// Shard `index` of `total` with the cases at `positions`.
    fn shard(index: usize, total: usize, positions: &[usize]) -> (String, CampaignReport) {
        let cases: Vec<CaseResult> = positions.iter().map(|&p| case(NAMES[p])).collect();
        let passed = cases.iter().filter(|c| c.passed).count();
        let report = CampaignReport {
            suite: "s".into(),
            file: "s.toml".into(),
            ecu: "BuiltinPid".into(),
            mode: "lockstep".into(),
            ecu_output: None,
            identity: SuiteIdentity {
                suite_sha256: "f00d".into(),
                cases_sha256: names_sha256(NAMES),
                cases: NAMES.len(),
                version: "0.1.0".into(),
                setup_sha256: String::new(),
            },
            shard: Some(ShardInfo {
                index,
                total,
                positions: positions.to_vec(),
            }),
            failed: cases.len() - passed,
            passed,
            not_run: 0,
            simulated_s: cases.len() as f64,
            wall_s: index as f64,
            varied: Vec::new(),
            cases,
        };
        (format!("shard-{index}.json"), report)
    }

    fn error(reports: Vec<(String, CampaignReport)>) -> String {
        merge(reports).unwrap_err().0
    }

    #[test]
    fn shards_merge_in_suite_order_with_the_counts_recomputed() {
        let m = merge(vec![
            shard(2, 3, &[1, 4]),
            shard(3, 3, &[3]),
            shard(1, 3, &[0, 2]),
        ])
        .unwrap();
        let names: Vec<&str> = m.cases.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, NAMES);
        assert_eq!((m.passed, m.failed, m.not_run), (4, 1, 0));
        assert_eq!(m.simulated_s, 5.0);
        assert_eq!(m.wall_s, 3.0, "the longest shard's");
        assert!(m.shard.is_none());
        assert_eq!(m.identity.cases_sha256, names_sha256(NAMES));
    }

    #[test]
    fn a_missing_or_duplicated_shard_is_named() {
        let e = error(vec![shard(1, 3, &[0, 2]), shard(3, 3, &[3])]);
        assert!(e.contains("shard 2/3 missing"), "{e}");
        assert!(
            e.contains("1 from shard-1.json, 3 from shard-3.json"),
            "{e}"
        );
        let e = error(vec![shard(1, 3, &[0, 1, 2, 3, 4])]);
        assert!(e.contains("shards 2/3, 3/3 missing"), "{e}");
        let (f, mut again) = shard(2, 3, &[1, 4]);
        again.wall_s = 9.0;
        let e = error(vec![
            shard(1, 3, &[0, 2]),
            shard(2, 3, &[1, 4]),
            (format!("copy-of-{f}"), again),
            shard(3, 3, &[3]),
        ]);
        assert!(
            e.contains("shard 2/3 is there twice: shard-2.json and copy-of-shard-2.json"),
            "{e}"
        );
    }

    #[test]
    fn shards_of_another_campaign_are_refused() {
        let other = |edit: fn(&mut CampaignReport)| {
            let (f, mut r) = shard(2, 2, &[1, 3, 4]);
            edit(&mut r);
            error(vec![shard(1, 2, &[0, 2]), (f, r)])
        };
        let e = other(|r| r.identity.suite_sha256 = "beef".into());
        assert!(
            e.contains("shard-2.json (shard 2/2): suite s (sha256 beef) differs"),
            "{e}"
        );
        let e = other(|r| r.identity.cases_sha256 = "beef".into());
        assert!(e.contains("case list"), "{e}");
        let e = other(|r| r.identity.version = "0.2.0".into());
        assert!(
            e.contains("rollplant version 0.2.0 differs from shard-1.json's 0.1.0"),
            "{e}"
        );
        let e = other(|r| r.ecu = "Silent".into());
        assert!(e.contains("ECU Silent"), "{e}");
        let e = other(|r| r.mode = "real time".into());
        assert!(e.contains("mode real time"), "{e}");
        let e = other(|r| {
            if let Some(s) = r.shard.as_mut() {
                s.total = 3;
            }
        });
        assert!(
            e.contains("shard count 3 differs from shard-1.json's 2"),
            "{e}"
        );
        let e = other(|r| r.shard = None);
        assert!(e.contains("shard-2.json: not a shard's report"), "{e}");
        assert!(error(Vec::new()).contains("no shard reports"));
    }

    #[test]
    fn a_case_in_two_shards_or_in_none_is_refused() {
        let e = error(vec![shard(1, 2, &[0, 2]), shard(2, 2, &[2, 3, 4])]);
        assert!(e.contains("case c is in shard 1/2 and in shard 2/2"), "{e}");
        let e = error(vec![shard(1, 2, &[0, 2]), shard(2, 2, &[3])]);
        assert!(
            e.contains("2 of the campaign's 5 cases are in no shard (the first: number 2"),
            "{e}"
        );
        // The right places, the wrong names.
        let (f, mut r) = shard(2, 2, &[1, 3, 4]);
        r.cases[0].name = "x".into();
        let e = error(vec![shard(1, 2, &[0, 2]), (f, r)]);
        assert!(e.contains("not the campaign's"), "{e}");
    }

    #[test]
    fn json_read_back_keeps_a_metric_that_never_happened() {
        let (_, r) = shard(1, 1, &[0, 1, 2, 3, 4]);
        let json = serde_json::to_string(&r).unwrap();
        let back = read_report(&json).unwrap();
        assert_eq!(
            r.cases[3].checks[0].line(),
            "first_abar_cmd_s = none, limit <= 1"
        );
        assert_eq!(back.cases[3].checks[0].line(), r.cases[3].checks[0].line());
        assert_eq!(serde_json::to_string(&back).unwrap(), json);
    }
}
