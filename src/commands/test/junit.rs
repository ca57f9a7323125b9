//! The verdicts as JUnit XML (the `quick-junit` crate, as cargo-nextest writes them): one
//! `testsuite`, one `testcase` per case, a `failure` listing each unmet expectation as
//! `metric = measured, limit`, `skipped` with why for a case that was not run, times in
//! seconds.

use std::time::Duration;

use quick_junit::{NonSuccessKind, Report, TestCase, TestCaseStatus, TestSuite};

use crate::campaign::CampaignReport;

/// The JUnit XML document of `report`.
pub fn junit_xml(report: &CampaignReport) -> anyhow::Result<String> {
    let mut suite = TestSuite::new(report.suite.as_str());
    for c in &report.cases {
        let status = if c.passed {
            TestCaseStatus::success()
        } else if let Some(why) = &c.not_run {
            let mut s = TestCaseStatus::skipped();
            s.set_message(why.as_str());
            s
        } else {
            let mut lines: Vec<String> = c
                .incomplete
                .iter()
                .map(|w| format!("incomplete: {w}"))
                .collect();
            lines.extend(c.checks.iter().filter(|k| !k.passed).map(|k| k.line()));
            let mut s = TestCaseStatus::non_success(NonSuccessKind::Failure);
            s.set_message(lines.first().cloned().unwrap_or_default());
            s.set_description(lines.join("\n"));
            s
        };
        let mut case = TestCase::new(c.name.as_str(), status);
        case.set_classname(report.suite.as_str());
        case.set_time(Duration::from_secs_f64(c.wall_s));
        let checks: Vec<String> = c
            .checks
            .iter()
            .map(|k| format!("{} {}", if k.passed { "ok  " } else { "FAIL" }, k.line()))
            .collect();
        case.set_system_out(checks.join("\n"));
        suite.add_test_case(case);
    }
    suite.set_time(Duration::from_secs_f64(report.wall_s));
    let mut junit = Report::new(format!("rollplant test {}", report.file));
    junit.add_test_suite(suite);
    Ok(junit.to_string()?)
}
