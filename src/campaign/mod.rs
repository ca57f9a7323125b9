//! `rollplant test`: ECU test campaigns. A suite file lists cases (a manoeuvre, faults to
//! inject, expectations on the run's metrics); each case runs the plant with its faults against
//! the ECU under test, and ends in a verdict. Reports: text, JSON, JUnit XML, and an HTML report
//! with a plot per case and the candump log of each.
//!
//! This version runs every case in lockstep with an ECU rollplant plays ([`BuiltinEcu`]): the
//! built-in PID, a weak variant of it, or a silent ECU.

pub mod html;
pub mod junit;
pub mod metrics;
pub mod run;
pub mod suite;
pub mod verdict;

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

pub use run::{BuiltinEcu, CampaignBus, CaseRun, run_case};
pub use suite::{Case, Suite, SuiteError, load_suite};
pub use verdict::{Check, judge};

use crate::bus::profile::BusArgs;

/// Options of `rollplant test`.
#[derive(Debug, Clone, clap::Args)]
pub struct TestArgs {
    /// The suite file (TOML; see hil-config/tests/).
    #[arg(value_name = "SUITE.toml")]
    pub suite: PathBuf,
    /// The ECU under test, played by rollplant.
    #[arg(long, value_enum, default_value = "builtin-pid")]
    pub ecu: BuiltinEcu,
    /// The bus profile.
    #[command(flatten)]
    pub bus: BusArgs,
    /// Plant settings file (default: the shipped hil-config/plant.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<String>,
    /// Vehicle parameter file (default: the paper's vehicle).
    #[arg(long, value_name = "FILE")]
    pub vehicle: Option<String>,
    /// Write the verdicts as JUnit XML.
    #[arg(long, value_name = "FILE")]
    pub junit: Option<PathBuf>,
    /// Write an HTML report (index.html, a plot and a candump log per case) into this folder.
    #[arg(long, value_name = "DIR")]
    pub report: Option<PathBuf>,
    /// Run only the cases whose name contains this text.
    #[arg(long, value_name = "NAME")]
    pub only: Option<String>,
    /// Print the results as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// One case's result.
#[derive(Debug, Clone, Serialize)]
pub struct CaseResult {
    /// The case's name.
    pub name: String,
    /// Whether every expectation held and the run completed.
    pub passed: bool,
    /// Why the run did not complete, if it did not.
    pub incomplete: Option<String>,
    /// Each expectation's outcome.
    pub checks: Vec<Check>,
    /// The faults injected, as the suite wrote them.
    pub faults: Vec<suite::FaultSpec>,
    /// Model time of the run, s.
    pub duration_s: f64,
    /// Wall time the case took, s.
    pub wall_s: f64,
    /// The run's record (for plots).
    #[serde(skip)]
    pub run: Option<CaseRun>,
}

/// A campaign's results.
#[derive(Debug, Clone, Serialize)]
pub struct CampaignReport {
    /// The suite's name.
    pub suite: String,
    /// The suite file.
    pub file: String,
    /// The ECU under test.
    pub ecu: BuiltinEcu,
    /// How the cases ran.
    pub mode: &'static str,
    /// Every case, in suite order.
    pub cases: Vec<CaseResult>,
    /// Cases that passed.
    pub passed: usize,
    /// Cases that failed.
    pub failed: usize,
    /// Model time of all cases, s.
    pub simulated_s: f64,
    /// Wall time of the campaign, s.
    pub wall_s: f64,
}

impl CampaignReport {
    /// The report as text: a line per case, and each failed check.
    pub fn text(&self) -> String {
        let mut t = format!(
            "suite {} ({}), ECU {:?}, {}\n",
            self.suite, self.file, self.ecu, self.mode
        );
        for c in &self.cases {
            t += &format!(
                "{} {:<28} {} checks, {:.1} s in {:.2} s\n",
                if c.passed { "PASS" } else { "FAIL" },
                c.name,
                c.checks.len(),
                c.duration_s,
                c.wall_s
            );
            if let Some(why) = &c.incomplete {
                t += &format!("     incomplete: {why}\n");
            }
            for k in c.checks.iter().filter(|k| !k.passed) {
                t += &format!("     {}\n", k.line());
            }
        }
        t += &format!(
            "{} passed, {} failed; {:.1} s simulated in {:.2} s wall time\n",
            self.passed, self.failed, self.simulated_s, self.wall_s
        );
        t
    }
}

/// Loads the suite and runs its cases (those matching `--only`), then judges them.
pub fn run_campaign(args: &TestArgs) -> anyhow::Result<CampaignReport> {
    let profile = Arc::new(args.bus.load()?);
    let dt = crate::config::load_plant(args.config.as_deref())?.dt;
    let suite = load_suite(&args.suite, &profile, dt)?;
    let bus = CampaignBus {
        profile,
        config: args.config.clone(),
        vehicle: args.vehicle.clone(),
        ecu: args.ecu,
    };
    let start = Instant::now();
    let selected: Vec<&Case> = suite
        .cases
        .iter()
        .filter(|c| args.only.as_ref().is_none_or(|o| c.name.contains(o)))
        .collect();
    if selected.is_empty() {
        anyhow::bail!(
            "--only {}: no case of {} matches",
            args.only.as_deref().unwrap_or(""),
            suite.file
        );
    }
    // Relative bounds need the cases they name: run those too, even if not selected.
    let needed: Vec<&Case> = suite
        .cases
        .iter()
        .filter(|c| {
            selected.iter().any(|s| s.name == c.name)
                || selected.iter().any(|s| {
                    s.expect.iter().any(|e| {
                        [&e.below_case, &e.not_above_case, &e.against]
                            .iter()
                            .any(|r| r.as_deref() == Some(&c.name))
                    })
                })
        })
        .collect();
    let mut runs: HashMap<String, (CaseRun, f64)> = HashMap::new();
    for (k, case) in needed.iter().enumerate() {
        let t0 = Instant::now();
        let channel = format!("campaign-{}-{k}", std::process::id());
        let run = run_case(case, &bus, &channel)?;
        runs.insert(case.name.clone(), (run, t0.elapsed().as_secs_f64()));
    }
    let records: HashMap<String, metrics::RunRecord> = runs
        .iter()
        .map(|(n, (r, _))| (n.clone(), r.record.clone()))
        .collect();
    let mut cases = Vec::new();
    for case in &selected {
        let (run, wall_s) = runs[&case.name].clone();
        let checks = judge(case, &run.record, &records);
        let passed = run.incomplete.is_none() && checks.iter().all(|c| c.passed);
        cases.push(CaseResult {
            name: case.name.clone(),
            passed,
            incomplete: run.incomplete.clone(),
            checks,
            faults: case.faults.iter().map(|(f, _)| f.clone()).collect(),
            duration_s: case.duration_s,
            wall_s,
            run: Some(run),
        });
    }
    let passed = cases.iter().filter(|c| c.passed).count();
    Ok(CampaignReport {
        suite: suite.name,
        file: suite.file,
        ecu: args.ecu,
        mode: "lockstep (plant and ECU stepped together on a manual clock, virtual bus)",
        failed: cases.len() - passed,
        passed,
        simulated_s: needed.iter().map(|c| c.duration_s).sum(),
        wall_s: start.elapsed().as_secs_f64(),
        cases,
    })
}
