//! `rollplant test`: ECU test campaigns. A suite file lists cases (a manoeuvre, faults to
//! inject, expectations on the run's metrics); each case runs the plant with its faults against
//! the ECU under test, and ends in a verdict. Reports: text, JSON, JUnit XML, and an HTML report
//! with a plot per case and the candump log of each.
//!
//! Three ways to run: in real time on a bus, the plant in-process and the ECU under test another
//! process (`--ecu-cmd`, or whatever is on the bus) or one rollplant plays ([`BuiltinEcu`]); the
//! same against a plant in another process (`--plant external`: faults by FAULT_CTRL, metrics
//! from the bus); or `--lockstep`, plant and a built-in ECU stepped together on a manual clock,
//! deterministic and as fast as the model allows.

mod external;
pub mod html;
pub mod junit;
pub mod metrics;
pub mod realtime;
pub mod run;
pub mod suite;
pub mod verdict;

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context;
use serde::Serialize;

pub use run::{BenchTiming, BuiltinEcu, CampaignBus, CaseRun, run_case};
pub use suite::{Case, Suite, SuiteError, load_suite};
pub use verdict::{Check, judge};

use crate::bus::profile::BusArgs;

/// Where the plant of a campaign runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PlantSide {
    /// In rollplant's process, with the case's faults scheduled in it.
    InProcess,
    /// Another process on the bus.
    External,
}

/// Options of `rollplant test`.
#[derive(Debug, Clone, clap::Args)]
pub struct TestArgs {
    /// The suite file (TOML; see hil-config/tests/).
    #[arg(value_name = "SUITE.toml")]
    pub suite: PathBuf,
    /// The ECU under test, played by rollplant (ignored with --ecu-cmd or --external-ecu).
    #[arg(long, value_enum, default_value = "builtin-pid")]
    pub ecu: BuiltinEcu,
    /// Start the ECU under test as a child process for the suite (`sh -c CMD`; its environment
    /// has ROLLPLANT_INTERFACE, ROLLPLANT_CHANNEL and ROLLPLANT_DBC); its output goes into the
    /// report.
    #[arg(long, value_name = "CMD", conflicts_with = "lockstep")]
    pub ecu_cmd: Option<String>,
    /// The ECU under test is already on the bus (rollplant sends no ABAR_CMD).
    #[arg(long, conflicts_with_all = ["lockstep", "ecu_cmd"])]
    pub external_ecu: bool,
    /// Where the plant runs: in this process (default), or `external`, already on the bus
    /// (`rollplant run --allow-fault-injection`): the faults then go to it as FAULT_CTRL, and
    /// the metrics come from the frames on the bus.
    #[arg(
        long,
        value_enum,
        default_value = "in-process",
        conflicts_with = "lockstep"
    )]
    pub plant: PlantSide,
    /// Run each case in lockstep (plant and built-in ECU stepped together, no clock): as fast as
    /// the model allows, identical run to run.
    #[arg(long)]
    pub lockstep: bool,
    /// The bus for real-time runs (default: the in-process virtual bus).
    #[command(flatten)]
    pub transport: crate::can::transport::TransportArgs,
    /// Real-time set-up of the plant loop (the driver's runs one priority below).
    #[command(flatten)]
    pub rt: crate::rt::RtArgs,
    /// Watching the campaign (real time, in-process plant): each case's plant serves Foxglove
    /// and PlotJuggler in turn (a viewer reconnects at each case) and records `--mcap FILE` as
    /// FILE with the case's name added (`run.mcap` -> `run-fig5-75-active.mcap`).
    #[command(flatten)]
    pub live: crate::live::LiveArgs,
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
    /// The fault bits the plant raised in the run.
    pub faults_seen: Vec<String>,
    /// Frames the plant rejected, by kind (a run measured from the bus lists only the kinds it
    /// can prove were 0: those whose status bit never came up).
    pub rejected: Vec<(String, u64)>,
    /// The timing of the loops rollplant ran for the case, their stalls included (real time).
    pub bench: Option<BenchTiming>,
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
    pub ecu: String,
    /// How the cases ran.
    pub mode: String,
    /// What the ECU process (`--ecu-cmd`) printed, if one ran.
    pub ecu_output: Option<String>,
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
            "suite {} ({}), ECU {}, {}\n",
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
            if let Some(b) = c.bench.as_ref().filter(|_| !c.passed) {
                t += &format!("     {}\n", b.line());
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
        dt,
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
    let external = args.ecu_cmd.is_some() || args.external_ecu;
    if args.lockstep && args.transport.interface != crate::can::transport::Interface::Virtual {
        anyhow::bail!("--lockstep runs on the in-process virtual bus: drop --interface");
    }
    if args.live.any() && (args.lockstep || args.plant == PlantSide::External) {
        anyhow::bail!(
            "--mcap, --foxglove and --plotjuggler watch the in-process plant of a real-time run: \
             drop --lockstep and --plant external (an external plant takes them itself)"
        );
    }
    if args.plant == PlantSide::External
        && args.transport.interface == crate::can::transport::Interface::Virtual
    {
        anyhow::bail!(
            "--plant external needs a bus another process shares: --interface udp_multicast or \
             socketcan"
        );
    }
    let work = match &args.report {
        Some(dir) => dir.clone(),
        None => std::env::temp_dir().join(format!("rollplant-test-{}", std::process::id())),
    };
    std::fs::create_dir_all(&work).with_context(|| format!("cannot create {}", work.display()))?;
    let mut ecu_process = match &args.ecu_cmd {
        Some(cmd) => Some(EcuProcess::start(
            cmd,
            &args.transport,
            &bus.profile,
            &work,
        )?),
        None => None,
    };
    let mut runs: HashMap<String, (CaseRun, f64)> = HashMap::new();
    for (k, case) in needed.iter().enumerate() {
        let t0 = Instant::now();
        let run = if args.lockstep {
            let channel = format!("campaign-{}-{k}", std::process::id());
            run_case(case, &bus, &channel)
        } else {
            let mut transport = args.transport.clone();
            if transport.interface == crate::can::transport::Interface::Virtual
                && transport.channel.is_none()
            {
                transport.channel = Some(format!("campaign-{}-{k}", std::process::id()));
            }
            let setup = realtime::RealTime {
                transport,
                bus_args: args.bus.clone(),
                rt: args.rt.clone(),
                external_ecu: external,
                external_plant: args.plant == PlantSide::External,
                live: args.live.clone(),
            };
            realtime::run_case_realtime(case, &bus, &setup, &work, &html::file_stem(&case.name))
        };
        let run = match run {
            Ok(run) => run,
            Err(e) => {
                if let Some(p) = ecu_process.take() {
                    p.stop();
                }
                return Err(e.context(format!("case {}", case.name)));
            }
        };
        if let Some(status) = ecu_process.as_mut().and_then(EcuProcess::exited) {
            let output = ecu_process.take().map(EcuProcess::stop).unwrap_or_default();
            anyhow::bail!(
                "the ECU process ended during case {} ({status}): {output}",
                case.name
            );
        }
        runs.insert(case.name.clone(), (run, t0.elapsed().as_secs_f64()));
    }
    let ecu_output = ecu_process.map(EcuProcess::stop);
    if args.report.is_none() {
        // Only the report keeps the plant's logs; without one they were scratch.
        let _ = std::fs::remove_dir_all(&work);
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
            faults_seen: run.record.faults.names(),
            rejected: run.record.rejected.clone(),
            bench: run.timing.clone(),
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
        ecu: match (&args.ecu_cmd, args.external_ecu) {
            (Some(cmd), _) => format!("`{cmd}`"),
            (None, true) => "the ECU already on the bus".into(),
            (None, false) => format!("{:?}", args.ecu),
        },
        mode: if args.lockstep {
            "lockstep (plant and ECU stepped together on a manual clock, virtual bus)".into()
        } else {
            format!(
                "real time on {} {}{}",
                args.transport.interface,
                args.transport.channel.as_deref().unwrap_or("(in-process)"),
                if args.plant == PlantSide::External {
                    ", the plant another process (faults by FAULT_CTRL, metrics from the bus)"
                } else {
                    ""
                }
            )
        },
        ecu_output,
        failed: cases.len() - passed,
        passed,
        simulated_s: needed.iter().map(|c| c.duration_s).sum(),
        wall_s: start.elapsed().as_secs_f64(),
        cases,
    })
}

/// The ECU under test as a child process (`--ecu-cmd`), its output collected into a file.
struct EcuProcess {
    child: std::process::Child,
    output: PathBuf,
}

impl EcuProcess {
    /// Starts `cmd` with the bus in its environment; fails if it ends within its first 0.5 s.
    fn start(
        cmd: &str,
        transport: &crate::can::transport::TransportArgs,
        profile: &crate::bus::BusProfile,
        work: &std::path::Path,
    ) -> anyhow::Result<Self> {
        let dbc = if profile.file() == crate::bus::profile::DEFAULT_PROFILE_PATH {
            let path = work.join("rollplant.dbc");
            std::fs::write(&path, crate::can::dbc::EMBEDDED_DBC)?;
            path
        } else {
            PathBuf::from(profile.dbc_file())
        };
        let dbc = std::fs::canonicalize(&dbc).unwrap_or(dbc);
        let output = work.join("ecu-output.txt");
        let log = std::fs::File::create(&output)
            .with_context(|| format!("cannot create {}", output.display()))?;
        let child = std::process::Command::new("sh")
            .args(["-c", &format!("exec {cmd}")])
            .env("ROLLPLANT_INTERFACE", transport.interface.to_string())
            .env(
                "ROLLPLANT_CHANNEL",
                transport.channel.clone().unwrap_or_default(),
            )
            .env("ROLLPLANT_DBC", &dbc)
            .stdout(log.try_clone()?)
            .stderr(log)
            .spawn()
            .with_context(|| format!("cannot start the ECU `{cmd}`"))?;
        let mut p = Self { child, output };
        std::thread::sleep(std::time::Duration::from_millis(500));
        if let Some(status) = p.exited() {
            let out = p.stop();
            anyhow::bail!("the ECU `{cmd}` ended at start ({status}): {out}");
        }
        Ok(p)
    }

    /// Its exit status, if it has ended.
    fn exited(&mut self) -> Option<std::process::ExitStatus> {
        self.child.try_wait().ok().flatten()
    }

    /// Stops it (SIGTERM, then SIGKILL after 2 s) and returns what it printed.
    fn stop(mut self) -> String {
        if self.exited().is_none() {
            let pid = nix::unistd::Pid::from_raw(self.child.id() as i32);
            let _ = nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM);
            let deadline = Instant::now() + std::time::Duration::from_secs(2);
            while self.exited().is_none() && Instant::now() < deadline {
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
        std::fs::read_to_string(&self.output).unwrap_or_default()
    }
}
