//! Writing a campaign's report, a run's or a merge's: JUnit XML, the HTML report, JSON or text
//! on stdout, and the exit status (1 when a case failed).

use std::path::Path;

use anyhow::Context;

use super::{html, junit};
use crate::campaign::CampaignReport;
use crate::commands::{CasesFailed, SuiteNotRun};

/// Where a report goes.
pub struct Outputs<'a> {
    /// JUnit XML to this file (`--junit`).
    pub junit: Option<&'a Path>,
    /// The HTML report into this folder (`--report`).
    pub html: Option<&'a Path>,
    /// JSON to this file (`--json-out`).
    pub json_out: Option<&'a Path>,
    /// JSON on stdout instead of text (`--json`).
    pub json: bool,
}

/// Writes `text` to `path`, its folder created.
fn write_file(path: &Path, text: &str) -> anyhow::Result<()> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("cannot create {}", parent.display()))?;
    }
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// Writes `report` to `to`'s files (the HTML report linking `written` and the JUnit file),
/// prints it as JSON (`to.json`) or text; an error (exit status 1) when a case failed, one of
/// [`SuiteNotRun`] (2) when a file could not be written.
pub fn publish(
    report: &CampaignReport,
    to: &Outputs,
    mut written: html::Written,
) -> anyhow::Result<()> {
    if let Some(path) = to.junit {
        // The report's index links it (or names its path, outside the report's folder).
        written.campaign.push((
            "the verdicts as JUnit XML (--junit)".into(),
            path.to_owned(),
        ));
        let xml = junit::junit_xml(report)?;
        write_file(path, &xml).map_err(|e| e.context(SuiteNotRun))?;
    }
    if let Some(path) = to.json_out {
        let json = serde_json::to_string_pretty(report)? + "\n";
        write_file(path, &json).map_err(|e| e.context(SuiteNotRun))?;
    }
    if let Some(dir) = to.html {
        html::write_report(report, dir, &written).map_err(|e| e.context(SuiteNotRun))?;
    }
    if to.json {
        println!("{}", serde_json::to_string_pretty(report)?);
    } else {
        print!("{}", report_text(report));
    }
    if report.failed > 0 {
        return Err(CasesFailed(report.failed, report.cases.len()).into());
    }
    Ok(())
}

/// The report as text: a line per case, and each failed check.
pub fn report_text(report: &CampaignReport) -> String {
    let r = report;
    {
        let mut t = format!(
            "suite {} ({}), ECU {}, {}\n",
            r.suite, r.file, r.ecu, r.mode
        );
        if let Some(s) = &r.shard {
            t += &format!(
                "shard {}/{}: {} of the campaign's {} cases (merge the shards' --json with \
                 `rollplant test merge`)\n",
                s.index,
                s.total,
                r.cases.len(),
                r.identity.cases
            );
        }
        for c in &r.cases {
            if let Some(why) = &c.not_run {
                t += &format!("NOT RUN {}\n     {why}\n", c.name);
                continue;
            }
            t += &format!(
                "{} {:<28} {} check{}, {:.1} s in {:.2} s\n",
                if c.passed { "PASS" } else { "FAIL" },
                c.name,
                c.checks.len(),
                if c.checks.len() == 1 { "" } else { "s" },
                c.duration_s,
                c.wall_s
            );
            if let Some(why) = &c.incomplete {
                t += &format!("     incomplete: {why}\n");
            }
            for k in c.checks.iter().filter(|k| !k.passed) {
                t += &format!("     {}\n", k.line());
            }
            if let Some(b) = c.bench.as_ref().filter(|_| !c.passed) {
                t += &format!("     {}\n", b.line());
            }
        }
        for v in &r.varied {
            t += &varied_line(v);
        }
        let not_run = match r.not_run {
            0 => String::new(),
            n => format!(", {n} not run"),
        };
        t += &format!(
            "{} passed, {} failed{not_run}; {:.1} s simulated in {:.2} s wall time\n",
            r.passed, r.failed, r.simulated_s, r.wall_s
        );
        t
    }
}

/// A varied case's summary: its pass rate, its worst variant with its values, and each
/// metric's spread over the variants.
pub fn varied_line(v: &crate::campaign::vary::VariedSummary) -> String {
    let mut t = format!(
        "VARIED {}: {} of {} variants passed ({:.1} %) over {}\n",
        v.case,
        v.passed,
        v.variants,
        v.pass_rate * 100.0,
        v.keys.join(", ")
    );
    if let Some(w) = &v.worst {
        let values: Vec<String> = w.values.iter().map(|(k, x)| format!("{k}={x}")).collect();
        t += &format!(
            "     worst {} ({}): {}{}\n",
            w.name,
            values.join(", "),
            w.check,
            w.margin
                .map(|m| format!(" (margin {:+.1} % of the bound)", m * 100.0))
                .unwrap_or_default()
        );
    }
    for s in &v.spreads {
        t += &format!(
            "     {} over {} variants: min {:.4}, median {:.4}, 95 % {:.4}, max {:.4}{}\n",
            s.metric,
            s.measured,
            s.min,
            s.median,
            s.p95,
            s.max,
            match s.failed {
                0 => String::new(),
                n => format!(" ({n} failed a check of it)"),
            }
        );
    }
    t
}
