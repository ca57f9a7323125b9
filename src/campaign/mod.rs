//! ECU test campaigns (`rollplant test`). A suite file lists cases (a manoeuvre, faults to
//! inject, expectations on the run's metrics); each case runs the plant with its faults against
//! the ECU under test, and ends in a verdict ([`run_cases`]). The command writes the reports.
//!
//! Three ways to run: in real time on a bus, the plant in-process and the ECU under test another
//! process (`--ecu-cmd`, or whatever is on the bus) or one rollplant plays ([`BuiltinEcu`]); the
//! same against a plant in another process (`--plant external`: faults by FAULT_CTRL, metrics
//! from the bus); or `--lockstep`, plant and a built-in ECU stepped together on a manual clock,
//! deterministic and as fast as the model allows.

mod driver;
mod external;
pub mod lockstep;
pub mod merge;
pub mod metrics;
mod realtime;
pub mod shard;
pub mod suite;
pub mod vary;
pub mod verdict;

use std::collections::{HashMap, HashSet};
use std::time::Instant;

use serde::{Deserialize, Serialize};

pub use driver::RealTime;
pub use lockstep::{BenchTiming, BuiltinEcu, CampaignBus, CaseRun, run_case};
pub use suite::{Case, Suite, SuiteError, load_suite};
pub use verdict::{Check, judge};

use crate::plant::{Plant, Recorder};

/// One case's result.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CaseResult {
    /// The case's name.
    pub name: String,
    /// Whether every expectation held and the run completed.
    pub passed: bool,
    /// Why the case was not run, if it was not (a case the plant under test cannot run: a road
    /// case against a plant in another process): neither passed nor failed.
    pub not_run: Option<String>,
    /// Why the run did not complete, if it did not.
    pub incomplete: Option<String>,
    /// Each expectation's outcome.
    pub checks: Vec<Check>,
    /// The fault bits the plant raised in the run.
    pub faults_seen: Vec<String>,
    /// Frames the plant rejected, by kind (a run measured from the bus lists only the kinds it
    /// can prove were 0: those whose status bit never came up).
    pub rejected: Vec<(String, u64)>,
    /// Timeouts per supervised input message (in-process plants only: from the bus, none).
    pub timeouts: Vec<(String, u64)>,
    /// The timing of the loops rollplant ran for the case, their stalls included (real time).
    pub bench: Option<BenchTiming>,
    /// The faults injected, as the suite wrote them.
    pub faults: Vec<suite::FaultSpec>,
    /// Model time of the run, s.
    pub duration_s: f64,
    /// Wall time the case took, s.
    pub wall_s: f64,
    /// The variant this case is, with its varied values, if it is one.
    pub variant: Option<vary::Variant>,
    /// The run's record, for plots (kept only when asked: see [`run_cases`]).
    #[serde(skip)]
    pub run: Option<CaseRun>,
}

/// A campaign's results (read back by [`merge::read_report`]).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CampaignReport {
    /// The suite's name.
    pub suite: String,
    /// The suite file.
    pub file: String,
    /// The ECU under test.
    pub ecu: String,
    /// How the cases ran.
    pub mode: String,
    /// What the ECU process (`--ecu-cmd`) printed, if one ran.
    pub ecu_output: Option<String>,
    /// The suite file, the case list and the rollplant version the campaign ran: what the
    /// shards of one campaign share ([`merge::merge`] checks it).
    pub identity: shard::SuiteIdentity,
    /// Which shard of the campaign this report is (`--shard K/N`), if it is one.
    pub shard: Option<shard::ShardInfo>,
    /// Every case, in suite order.
    pub cases: Vec<CaseResult>,
    /// Each varied case's verdicts summed up: pass rate and worst variant ([`vary::summarize`]).
    pub varied: Vec<vary::VariedSummary>,
    /// Cases that passed.
    pub passed: usize,
    /// Cases that failed.
    pub failed: usize,
    /// Cases that were not run (each says why: [`CaseResult::not_run`]).
    pub not_run: usize,
    /// Model time of all cases, s.
    pub simulated_s: f64,
    /// Wall time of the campaign, s.
    pub wall_s: f64,
}

/// How a campaign's cases run.
#[derive(Debug, Clone)]
pub enum Mode {
    /// Plant and a built-in ECU stepped together on a manual clock over the in-process virtual
    /// bus: deterministic, as fast as the model allows; `jobs` cases at a time on as many
    /// threads (the results are those of one at a time).
    Lockstep {
        /// Cases run at once (1: one after another).
        jobs: usize,
    },
    /// In real time on a bus.
    RealTime(RealTime),
}

/// What a real-time case's in-process plant records for the command running the campaign (its
/// CSV and candump log, its viewers), besides the campaign's own record of the run.
pub trait PlantLogs {
    /// The recorder for `case`'s plant `plant`, on `interface` (the name its candump lines carry).
    fn start(&mut self, case: &Case, plant: &Plant, interface: &str) -> anyhow::Result<Recorder>;
    /// The case's plant has stopped: close what [`PlantLogs::start`] opened.
    fn finish(&mut self) -> anyhow::Result<()>;
}

/// Logs nothing.
impl PlantLogs for () {
    fn start(&mut self, _: &Case, _: &Plant, _: &str) -> anyhow::Result<Recorder> {
        Ok(Recorder::none())
    }
    fn finish(&mut self) -> anyhow::Result<()> {
        Ok(())
    }
}

/// A case that was not run, and why.
fn not_run(case: &Case, why: String) -> CaseResult {
    CaseResult {
        name: case.name.clone(),
        passed: false,
        not_run: Some(why),
        incomplete: None,
        checks: Vec::new(),
        faults_seen: Vec::new(),
        rejected: Vec::new(),
        timeouts: Vec::new(),
        bench: None,
        faults: case.faults.iter().map(|(f, _)| f.clone()).collect(),
        duration_s: case.duration_s,
        wall_s: 0.0,
        variant: case.variant.clone(),
        run: None,
    }
}

/// A run judged against `records` (the runs of the cases it names).
fn result(
    case: &Case,
    run: CaseRun,
    wall_s: f64,
    records: &HashMap<String, metrics::RunRecord>,
    keep_runs: bool,
) -> CaseResult {
    let checks = judge(case, &run.record, records);
    let passed = run.incomplete.is_none() && checks.iter().all(|c| c.passed);
    // A variant's trace is kept only when it failed: a report plots the failing ones, and
    // memory stays flat in the number of variants that pass.
    let keep = keep_runs && (case.variant.is_none() || !passed);
    CaseResult {
        name: case.name.clone(),
        passed,
        not_run: None,
        incomplete: run.incomplete.clone(),
        checks,
        faults_seen: run.record.faults.names(),
        rejected: run.record.rejected.clone(),
        timeouts: run.record.timeouts.clone(),
        bench: run.timing.clone(),
        faults: case.faults.iter().map(|(f, _)| f.clone()).collect(),
        duration_s: case.duration_s,
        wall_s,
        variant: case.variant.clone(),
        run: keep.then_some(run),
    }
}

/// The cases a campaign ran, judged.
#[derive(Debug, Clone)]
pub struct CaseResults {
    /// The selected cases, in suite order.
    pub cases: Vec<CaseResult>,
    /// Model time of every case run (those the selected ones' relative bounds need too), s.
    pub simulated_s: f64,
}

use shard::references;

/// Runs the `selected` cases of `suite` (and those their relative bounds name) one after
/// another, judging each as soon as the cases it is measured against have run. Memory stays
/// bounded by one case's trace: a case's record is kept only while another case still needs it,
/// and its trace (`CaseResult::run`, for plots) only with `keep_runs`, and of a variant only
/// when it failed. `after_case` is called
/// after each case's run (an error there ends the campaign: an ECU process that ended, say); an
/// error of a case's run ends it too, with the case's name. A case the plant under test cannot
/// run (a road case against a plant in another process) is not run, and says why; a case measured against it then
/// fails its relative bounds, as against any case that did not run.
pub fn run_cases(
    suite: &Suite,
    selected: &[&Case],
    bus: &CampaignBus,
    mode: &Mode,
    logs: &mut dyn PlantLogs,
    keep_runs: bool,
    after_case: &mut dyn FnMut(&Case) -> anyhow::Result<()>,
) -> anyhow::Result<CaseResults> {
    let is_selected = |c: &Case| selected.iter().any(|s| s.name == c.name);
    let referenced: HashSet<&str> = selected.iter().flat_map(|c| references(c)).collect();
    // Relative bounds need the cases they name: run those too, even if not selected.
    // Each case's references run just before it (in suite order otherwise): a record is then
    // held only until the cases measured against it are judged, whatever the suite's order (a
    // varied case against its varied reference: variant k after the reference's variant k).
    let by_name: HashMap<&str, &Case> = suite.cases.iter().map(|c| (c.name.as_str(), c)).collect();
    let position: HashMap<&str, usize> = suite
        .cases
        .iter()
        .enumerate()
        .map(|(k, c)| (c.name.as_str(), k))
        .collect();
    // The suite position of each referenced case's first reader.
    let mut first_reader: HashMap<&str, usize> = HashMap::new();
    for c in selected {
        for r in references(c) {
            let k = position.get(c.name.as_str()).copied().unwrap_or(0);
            let e = first_reader.entry(r).or_insert(k);
            *e = (*e).min(k);
        }
    }
    let mut needed: Vec<&Case> = Vec::new();
    let mut placed: HashSet<&str> = HashSet::new();
    fn place<'a>(
        c: &'a Case,
        by_name: &HashMap<&str, &'a Case>,
        placed: &mut HashSet<&'a str>,
        needed: &mut Vec<&'a Case>,
    ) {
        if !placed.insert(c.name.as_str()) {
            return;
        }
        for r in references(c) {
            if let Some(case) = by_name.get(r) {
                place(case, by_name, placed, needed);
            }
        }
        needed.push(c);
    }
    for (k, c) in suite.cases.iter().enumerate() {
        let deferred = first_reader.get(c.name.as_str()).is_some_and(|&r| r > k);
        if is_selected(c) && !deferred {
            place(c, &by_name, &mut placed, &mut needed);
        }
    }
    // A reference whose readers are all placed already (none should be left).
    for c in &suite.cases {
        if referenced.contains(c.name.as_str()) {
            place(c, &by_name, &mut placed, &mut needed);
        }
    }
    // How many selected cases still wait for each reference's record.
    let mut readers: HashMap<&str, usize> = HashMap::new();
    for c in selected {
        for r in references(c).collect::<HashSet<_>>() {
            *readers.entry(r).or_default() += 1;
        }
    }
    let mut records: HashMap<String, metrics::RunRecord> = HashMap::new();
    let mut waiting: Vec<(&Case, CaseRun, f64)> = Vec::new();
    let mut judged: HashMap<String, CaseResult> = HashMap::new();
    let mut take = |k: usize, run: Option<anyhow::Result<(CaseRun, f64)>>| -> anyhow::Result<()> {
        let case = needed[k];
        let Some(run) = run else {
            if let Some(why) = external::cannot_run(case) {
                judged.insert(case.name.clone(), not_run(case, why));
            }
            return Ok(());
        };
        let (run, wall_s) = run.map_err(|e| e.context(format!("case {}", case.name)))?;
        after_case(case)?;
        if referenced.contains(case.name.as_str()) {
            records.insert(case.name.clone(), run.record.clone());
        }
        if is_selected(case) {
            waiting.push((case, run, wall_s));
        }
        let (ready, still): (Vec<_>, Vec<_>) = std::mem::take(&mut waiting)
            .into_iter()
            .partition(|(c, _, _)| references(c).all(|r| records.contains_key(r)));
        waiting = still;
        for (c, run, wall_s) in ready {
            judged.insert(c.name.clone(), result(c, run, wall_s, &records, keep_runs));
            for r in references(c).collect::<HashSet<_>>() {
                if let Some(n) = readers.get_mut(r) {
                    *n -= 1;
                    if *n == 0 {
                        records.remove(r);
                    }
                }
            }
        }
        Ok(())
    };
    // Lockstep cases run `jobs` at a time, at most a few per job ahead of the one taken next
    // (memory stays a few traces per job); their results are taken in suite order, as one at a
    // time would.
    match mode {
        Mode::Lockstep { jobs } if *jobs > 1 => in_order(
            &needed,
            *jobs,
            *jobs * 4,
            |k, case| run_one(case, k, bus, mode, &mut (), keep_runs),
            &mut take,
        )?,
        _ => {
            for (k, case) in needed.iter().enumerate() {
                take(k, run_one(case, k, bus, mode, logs, keep_runs))?;
            }
        }
    }
    // A reference to a case that did not run is judged as such.
    for (c, run, wall_s) in waiting {
        judged.insert(c.name.clone(), result(c, run, wall_s, &records, keep_runs));
    }
    let cases = selected
        .iter()
        .filter_map(|c| judged.remove(&c.name))
        .collect();
    Ok(CaseResults {
        cases,
        simulated_s: needed.iter().map(|c| c.duration_s).sum(),
    })
}

/// Runs `case` (the `k`-th of the campaign): its run and wall time, `None` when the plant under
/// test cannot run it ([`external::cannot_run`]). A lockstep run records its frames only when
/// the runs are kept (`keep_runs`: a report's candump logs).
fn run_one(
    case: &Case,
    k: usize,
    bus: &CampaignBus,
    mode: &Mode,
    logs: &mut dyn PlantLogs,
    keep_runs: bool,
) -> Option<anyhow::Result<(CaseRun, f64)>> {
    let t0 = Instant::now();
    let channel = format!("campaign-{}-{k}", std::process::id());
    let run = match mode {
        Mode::Lockstep { .. } => run_case(case, bus, &channel, keep_runs),
        Mode::RealTime(setup) => {
            if setup.external_plant && external::cannot_run(case).is_some() {
                return None;
            }
            let mut setup = setup.clone();
            let transport = &mut setup.transport;
            if transport.interface == crate::can::transport::Interface::Virtual
                && transport.channel.is_none()
            {
                transport.channel = Some(channel);
            }
            if setup.external_plant {
                external::run_case_external(case, bus, &setup)
            } else {
                realtime::run_case_realtime(case, bus, &setup, logs)
            }
        }
    };
    Some(run.map(|r| (r, t0.elapsed().as_secs_f64())))
}

/// `f` over `items` on `jobs` threads, each taking the next item, and `take` of each result in
/// `items`' order, as soon as it and those before it are done; at most `ahead` items are run
/// or waiting to be taken at once. An error of `take` stops the run (the items running finish,
/// no more start) and is returned.
fn in_order<T: Sync, R: Send>(
    items: &[T],
    jobs: usize,
    ahead: usize,
    f: impl Fn(usize, &T) -> R + Sync,
    take: &mut dyn FnMut(usize, R) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
    use std::sync::atomic::{AtomicBool, Ordering};
    let (todo_tx, todo_rx) = crossbeam_channel::unbounded::<usize>();
    let (done_tx, done_rx) = crossbeam_channel::unbounded::<(usize, std::thread::Result<R>)>();
    let stop = AtomicBool::new(false);
    let ahead = ahead.max(jobs);
    std::thread::scope(|s| {
        // Dropped when this closure returns (an error, a panic resumed): the workers then end.
        let todo_tx = todo_tx;
        for _ in 0..jobs.min(items.len()) {
            let (todo_rx, done_tx, f, stop) = (todo_rx.clone(), done_tx.clone(), &f, &stop);
            s.spawn(move || {
                for k in todo_rx {
                    if stop.load(Ordering::Relaxed) {
                        break;
                    }
                    let r = catch_unwind(AssertUnwindSafe(|| f(k, &items[k])));
                    if done_tx.send((k, r)).is_err() {
                        break;
                    }
                }
            });
        }
        drop(done_tx);
        let mut issued = 0;
        let issue = |issued: &mut usize| {
            if *issued < items.len() {
                let _ = todo_tx.send(*issued);
                *issued += 1;
            }
        };
        for _ in 0..ahead {
            issue(&mut issued);
        }
        let mut done: std::collections::BTreeMap<usize, std::thread::Result<R>> =
            Default::default();
        for next in 0..items.len() {
            let r = loop {
                if let Some(r) = done.remove(&next) {
                    break r.unwrap_or_else(|panic| resume_unwind(panic));
                }
                // Every issued item's result comes back, a panic's too.
                let (k, r) = done_rx
                    .recv()
                    .expect("the workers outlive the issued items");
                done.insert(k, r);
            };
            if let Err(e) = take(next, r) {
                stop.store(true, Ordering::Relaxed);
                return Err(e);
            }
            issue(&mut issued);
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::in_order;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[test]
    fn results_are_taken_in_order_and_an_error_stops_the_items_not_yet_issued() {
        // Item k takes longer the smaller k is: they finish out of order.
        let items: Vec<u64> = (0..40).collect();
        let slow = |k: usize, x: &u64| {
            std::thread::sleep(std::time::Duration::from_micros(200 * (40 - k as u64)));
            x * 10
        };
        let mut seen = Vec::new();
        in_order(&items, 3, 6, slow, &mut |k, r| {
            seen.push((k, r));
            Ok(())
        })
        .unwrap();
        assert_eq!(
            seen,
            (0..40).map(|k| (k, k as u64 * 10)).collect::<Vec<_>>()
        );

        let ran = AtomicUsize::new(0);
        let e = in_order(
            &items,
            2,
            4,
            |_, x| {
                ran.fetch_add(1, Ordering::Relaxed);
                *x
            },
            &mut |k, _| {
                if k == 5 {
                    anyhow::bail!("stop at 5")
                } else {
                    Ok(())
                }
            },
        )
        .unwrap_err();
        assert_eq!(e.to_string(), "stop at 5");
        // Items 0-5 were taken, at most 4 more were issued before the error.
        let ran = ran.load(Ordering::Relaxed);
        assert!((6..=10).contains(&ran), "{ran} items ran");
    }

    #[test]
    #[should_panic(expected = "item 3 panicked")]
    fn a_panic_of_an_item_reaches_the_caller() {
        let items: Vec<usize> = (0..10).collect();
        let _ = in_order(
            &items,
            2,
            4,
            |_, &x| {
                assert!(x != 3, "item 3 panicked");
                x
            },
            &mut |_, _| Ok(()),
        );
    }
}
