//! `rollplant test`: a campaign of a suite's cases against an ECU, its arguments checked, the
//! ECU under test started (`--ecu-cmd`), the plant's logs and viewers handed to each real-time
//! case, and the reports written: text, JSON, JUnit XML ([`junit`]) and an HTML report with a
//! plot and the bus's candump log per case, linking every file the campaign wrote ([`html`]). Exit status 0 when every case passes, 1
//! when any fails, 2 when the suite could not run.

pub mod html;
pub mod junit;
pub mod merge;
mod output;

pub use output::{report_text, varied_line};

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use anyhow::Context;

use super::SuiteNotRun;
use super::args::BusArgs;
use super::args::LiveArgs;
use super::args::TransportArgs;
use super::recorder::{PlantRecorder, RecorderSettings};
use crate::campaign::shard::{self, Shard, ShardInfo, SuiteIdentity};
use crate::campaign::{
    BuiltinEcu, CampaignBus, CampaignReport, Case, Mode, PlantLogs, RealTime, load_suite, run_cases,
};
use crate::can::transport::Interface;
use crate::live::LiveOptions;
use crate::plant::{Plant, Recorder};

/// Where the plant of a campaign runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PlantSide {
    /// In rollplant's process, with the case's faults scheduled in it.
    InProcess,
    /// Another process on the bus.
    External,
}

/// Which shard of the campaign to run (`--shard`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShardChoice {
    /// This one.
    Given(Shard),
    /// The one the environment names ([`Shard::from_env`]).
    Env,
}

/// `K/N` or `env`, for clap.
fn parse_shard(s: &str) -> Result<ShardChoice, String> {
    if s == "env" {
        return Ok(ShardChoice::Env);
    }
    s.parse().map(ShardChoice::Given).map_err(|e| e.to_string())
}

/// What `rollplant test` does besides running a suite.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum TestCommand {
    /// Merge the JSON reports of a campaign's shards (`rollplant test SUITE --shard K/N
    /// --json-out FILE`) into one report, the one an unsharded run gives apart from wall times:
    /// text (or --json), --json-out, --junit, --report. Checks that they are shards of one
    /// campaign (suite file, case list, rollplant version, ECU, mode) and that every shard 1..N
    /// and every case is there exactly once; otherwise an error naming the shard (exit status
    /// 2). Exit status 0 when every case passed, 1 when any failed, as `rollplant test`.
    Merge(merge::MergeArgs),
}

/// Options of `rollplant test`.
#[derive(Debug, Clone, clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct TestArgs {
    /// The suite file (TOML; see hil-config/tests/).
    #[arg(value_name = "SUITE.toml", required = true)]
    pub suite: Option<PathBuf>,
    /// `merge`: the shards' reports merged.
    #[command(subcommand)]
    pub command: Option<TestCommand>,
    /// The ECU under test, played by rollplant (ignored with --ecu-cmd or --external-ecu).
    #[arg(long, value_enum, default_value = "builtin-pid")]
    pub ecu: BuiltinEcu,
    /// Start the ECU under test as a child process for the suite (`sh -c CMD`, in a process
    /// group of its own that gets SIGTERM at the end, SIGKILL 2 s later; its environment has
    /// ROLLPLANT_INTERFACE, ROLLPLANT_CHANNEL and ROLLPLANT_DBC); the end of its output (64 KiB)
    /// goes into the report.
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
    /// With --lockstep: run this many cases at once, on as many threads (default: the number of
    /// cores); the verdicts are those of `--jobs 1`. Real-time runs take one case at a time.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..))]
    pub jobs: Option<u16>,
    /// The bus for real-time runs (default: the in-process virtual bus).
    #[command(flatten)]
    pub transport: TransportArgs,
    /// Real-time set-up of the plant loop (the driver's runs one priority below).
    #[command(flatten)]
    pub rt: super::args::RtArgs,
    /// Watching the campaign (real time, in-process plant): each case's plant serves Foxglove
    /// and PlotJuggler in turn (a viewer reconnects at each case) and records `--mcap FILE` as
    /// FILE with the case's name added (`run.mcap` -> `run-fig5-75-active.mcap`).
    #[command(flatten)]
    pub live: LiveArgs,
    /// The bus profile.
    #[command(flatten)]
    pub bus: BusArgs,
    /// Plant settings file (default: the shipped hil-config/plant.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<String>,
    /// Vehicle parameter file (default: the paper's vehicle).
    #[arg(long, value_name = "FILE")]
    pub vehicle: Option<String>,
    /// Write the verdicts as JUnit XML (its folder is created; the --report index links it).
    #[arg(long, value_name = "FILE")]
    pub junit: Option<PathBuf>,
    /// Write an HTML report (index.html, a plot and a candump log per case) into this folder.
    #[arg(long, value_name = "DIR")]
    pub report: Option<PathBuf>,
    /// Run only the cases whose name contains this text.
    #[arg(long, value_name = "NAME")]
    pub only: Option<String>,
    /// Run only shard K of N (1-based) of the cases (of those --only names), for a campaign
    /// spread over machines that never talk: cases measured against each other (below_case,
    /// not_above_case, against) stay in one shard, and the groups are dealt to the shards in the
    /// order of a SHA-256 of their first case's name, each to the shard with the fewest
    /// simulated seconds so far, so every shard computes the same slices. `env` reads K/N from
    /// ROLLPLANT_SHARD=K/N, GitLab's CI_NODE_INDEX and CI_NODE_TOTAL (1-based), or a Kubernetes
    /// Indexed Job's JOB_COMPLETION_INDEX (0-based) with ROLLPLANT_SHARDS=N; missing,
    /// contradictory or out of range is an error (exit status 2). Merge the shards' --json-out
    /// files with `rollplant test merge`.
    #[arg(long, value_name = "K/N|env", value_parser = parse_shard)]
    pub shard: Option<ShardChoice>,
    /// Print the results as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Write the results as one JSON object to this file too (its folder is created), the text
    /// still printed: what `rollplant test merge` reads of a shard.
    #[arg(long, value_name = "FILE")]
    pub json_out: Option<PathBuf>,
}

/// A campaign run: its results, and the files it wrote for the HTML report to link.
pub struct Campaign {
    /// The results.
    pub report: CampaignReport,
    /// The files written into `--report DIR` (the plant's logs per case, the ECU's output).
    pub written: html::Written,
}

/// The hash of the files besides the suite that decide the campaign's verdicts (see
/// [`SuiteIdentity::setup_sha256`]): the plant config, the vehicle file, the bus profile and
/// its DBC (none of them given: the built-in ones), and each road file the cases read.
fn setup_sha256(
    args: &TestArgs,
    profile: &crate::bus::BusProfile,
    cases: &[&Case],
) -> anyhow::Result<String> {
    let read = |path: &str| std::fs::read(path).with_context(|| format!("cannot read {path}"));
    let given = |path: Option<&str>| path.map(read).transpose();
    let builtin_profile =
        profile.file() == crate::bus::profile::DEFAULT_PROFILE_PATH && args.bus.profile.is_none();
    let mut files: Vec<(String, Option<Vec<u8>>)> = vec![
        ("plant config".into(), given(args.config.as_deref())?),
        ("vehicle".into(), given(args.vehicle.as_deref())?),
        (
            "bus profile".into(),
            given((!builtin_profile).then_some(profile.file()))?,
        ),
        (
            "DBC".into(),
            given((!builtin_profile).then_some(profile.dbc_file()))?,
        ),
    ];
    let mut paths: Vec<&str> = cases
        .iter()
        .filter_map(|c| c.road.as_ref().map(|r| r.file.as_str()))
        .collect();
    paths.sort_unstable();
    paths.dedup();
    // A road by its file's name (its folder differs from machine to machine) and bytes.
    let mut roads = Vec::new();
    for path in paths {
        let name = Path::new(path).file_name().unwrap_or_default();
        roads.push((
            format!("road {}", name.to_string_lossy()),
            Some(read(path)?),
        ));
    }
    roads.sort();
    files.extend(roads);
    let files: Vec<(&str, Option<&[u8]>)> = files
        .iter()
        .map(|(n, b)| (n.as_str(), b.as_deref()))
        .collect();
    Ok(crate::campaign::shard::setup_sha256(&files))
}

/// Loads the suite and runs its cases (those matching `--only`), then judges them.
pub fn run_campaign(args: &TestArgs) -> anyhow::Result<Campaign> {
    let Some(suite_path) = &args.suite else {
        anyhow::bail!("no suite file given (rollplant test SUITE.toml)");
    };
    let shard = match args.shard {
        Some(ShardChoice::Given(s)) => Some(s),
        Some(ShardChoice::Env) => Some(Shard::from_env(|name| std::env::var(name).ok())?),
        None => None,
    };
    let profile = Arc::new(args.bus.load()?);
    let settings = crate::config::load_plant(args.config.as_deref())?;
    let suite = load_suite(suite_path, &profile, settings.dt)?;
    let suite_bytes = std::fs::read(suite_path)
        .with_context(|| format!("cannot read {}", suite_path.display()))?;
    // Read and checked once: the stability check takes a few milliseconds per vehicle.
    let vehicle = match &args.vehicle {
        Some(path) => crate::config::load_vehicle_for_step(path, settings.dt)?,
        None => crate::model::VehicleParams::paper(),
    };
    let bus = CampaignBus::new(profile, settings, vehicle, args.ecu);
    check_options(args)?;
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
    let identity = SuiteIdentity {
        setup_sha256: setup_sha256(args, &bus.profile, &selected)?,
        ..SuiteIdentity::of(&suite_bytes, &selected)
    };
    let (selected, shard) = match shard {
        Some(s) => {
            let (owned, positions) = shard::slice(&suite, &selected, s);
            let info = ShardInfo {
                index: s.index,
                total: s.total,
                positions,
            };
            (owned, Some(info))
        }
        None => (selected, None),
    };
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
    let mode = mode_of(args);
    let mut logs = CaseLogs {
        // Only the report keeps the plant's logs.
        dir: args.report.clone(),
        live: args.live.options(),
        open: None,
        written: Vec::new(),
    };
    let results = run_cases(
        &suite,
        &selected,
        &bus,
        &mode,
        &mut logs,
        // Only the HTML report plots the traces: without one, memory stays one case's worth.
        args.report.is_some(),
        &mut |case| match ecu_process.as_mut().and_then(EcuProcess::exited) {
            Some(_) => {
                let reason = ecu_process.take().map(|p| p.stop().reason());
                anyhow::bail!(
                    "the ECU process ended during case {} ({})",
                    case.name,
                    reason.unwrap_or_default()
                )
            }
            None => Ok(()),
        },
    );
    let results = match results {
        Ok(r) => r,
        Err(e) => {
            if let Some(p) = ecu_process.take() {
                p.stop();
            }
            return Err(e);
        }
    };
    let mut written = html::Written {
        campaign: Vec::new(),
        cases: logs.written,
    };
    let ecu_output = ecu_process.map(|p| {
        written.campaign.extend(p.written.clone());
        p.stop().output
    });
    if args.report.is_none() {
        let _ = std::fs::remove_dir_all(&work);
    }
    let passed = results.cases.iter().filter(|c| c.passed).count();
    let not_run = results.cases.iter().filter(|c| c.not_run.is_some()).count();
    let report = CampaignReport {
        suite: suite.name,
        file: suite.file,
        ecu: ecu_text(args),
        mode: mode_text(args),
        ecu_output,
        identity,
        shard,
        failed: results.cases.len() - passed - not_run,
        passed,
        not_run,
        simulated_s: results.simulated_s,
        wall_s: start.elapsed().as_secs_f64(),
        varied: crate::campaign::vary::summarize(&results.cases),
        cases: results.cases,
    };
    Ok(Campaign { report, written })
}

/// Refuses option combinations that cannot run.
fn check_options(args: &TestArgs) -> anyhow::Result<()> {
    if !args.lockstep && args.jobs.is_some_and(|n| n > 1) {
        anyhow::bail!(
            "--jobs runs lockstep cases at once: add --lockstep (real-time cases run one at a \
             time)"
        );
    }
    if args.lockstep && args.transport.interface != Interface::Virtual {
        anyhow::bail!("--lockstep runs on the in-process virtual bus: drop --interface");
    }
    if args.live.options().any() && (args.lockstep || args.plant == PlantSide::External) {
        anyhow::bail!(
            "--mcap, --foxglove and --plotjuggler watch the in-process plant of a real-time run: \
             drop --lockstep and --plant external (an external plant takes them itself)"
        );
    }
    if args.plant == PlantSide::External && args.transport.interface == Interface::Virtual {
        anyhow::bail!(
            "--plant external needs a bus another process shares: --interface udp_multicast or \
             socketcan"
        );
    }
    Ok(())
}

/// How the cases run: lockstep, or in real time on the bus the options name.
fn mode_of(args: &TestArgs) -> Mode {
    if args.lockstep {
        Mode::Lockstep {
            jobs: args.jobs.map_or_else(
                || std::thread::available_parallelism().map_or(1, |n| n.get()),
                usize::from,
            ),
        }
    } else {
        Mode::RealTime(RealTime {
            transport: args.transport.endpoint(),
            rt: args.rt.options(),
            clock: args.rt.clock(),
            external_ecu: args.ecu_cmd.is_some() || args.external_ecu,
            external_plant: args.plant == PlantSide::External,
        })
    }
}

/// The ECU under test, for the report.
fn ecu_text(args: &TestArgs) -> String {
    match (&args.ecu_cmd, args.external_ecu) {
        (Some(cmd), _) => format!("`{cmd}`"),
        (None, true) => "the ECU already on the bus".into(),
        (None, false) => format!("{:?}", args.ecu),
    }
}

/// How the cases ran, for the report.
fn mode_text(args: &TestArgs) -> String {
    if args.lockstep {
        "lockstep (plant and ECU stepped together on a manual clock, virtual bus)".into()
    } else {
        format!(
            "real time on {} {}{}",
            args.transport.interface,
            args.transport.channel.as_deref().unwrap_or("(in-process)"),
            if args.plant == PlantSide::External {
                ", the plant another process (faults by FAULT_CTRL; metrics from the bus, so a \
                 sensor fault shows in them: what the ECU saw, not what the vehicle did)"
            } else {
                ""
            }
        )
    }
}

/// The in-process plant's logs of each real-time case: with `--report`, its CSV and candump log
/// there (`NAME.plant.csv`, `NAME.plant.log`); its viewers, each case's MCAP file named after it.
struct CaseLogs {
    dir: Option<PathBuf>,
    live: LiveOptions,
    open: Option<Arc<Mutex<PlantRecorder>>>,
    /// The files created, by case: (case, what, path).
    written: Vec<(String, String, PathBuf)>,
}

impl PlantLogs for CaseLogs {
    fn start(&mut self, case: &Case, plant: &Plant, interface: &str) -> anyhow::Result<Recorder> {
        let stem = html::file_stem(&case.name);
        let settings = RecorderSettings {
            csv: self
                .dir
                .as_ref()
                .map(|d| d.join(format!("{stem}.plant.csv"))),
            candump: self
                .dir
                .as_ref()
                .map(|d| d.join(format!("{stem}.plant.log"))),
            live: LiveOptions {
                mcap: self.live.mcap.as_deref().map(|p| per_case(p, &stem)),
                ..self.live.clone()
            },
        };
        let recorder = Arc::new(Mutex::new(PlantRecorder::start(
            &settings, plant, interface,
        )?));
        let files = [
            (
                "the plant's state every tick (CSV)".to_owned(),
                settings.csv,
            ),
            (
                format!("every frame the plant read and sent, on {interface} (candump log)"),
                settings.candump,
            ),
            ("the plant's MCAP recording".to_owned(), settings.live.mcap),
        ];
        self.written.extend(
            files
                .into_iter()
                .filter_map(|(what, path)| Some((case.name.clone(), what, path?))),
        );
        let hook = PlantRecorder::hook(&recorder);
        self.open = Some(recorder);
        Ok(hook)
    }

    fn finish(&mut self) -> anyhow::Result<()> {
        if let Some(r) = self.open.take() {
            r.lock().expect("recorder lock").finish()?;
        }
        Ok(())
    }
}

/// `path` with `-stem` before its extension: `run.mcap` -> `run-fig5-75-active.mcap`.
fn per_case(path: &Path, stem: &str) -> PathBuf {
    let name = match (path.file_stem(), path.extension()) {
        (Some(s), Some(e)) => format!("{}-{stem}.{}", s.to_string_lossy(), e.to_string_lossy()),
        (Some(s), None) => format!("{}-{stem}", s.to_string_lossy()),
        _ => format!("{stem}.mcap"),
    };
    path.with_file_name(name)
}

/// The ECU under test as a child process (`--ecu-cmd`): `sh -c CMD` in a process group of its
/// own, its output collected into a file.
struct EcuProcess {
    child: std::process::Child,
    output: PathBuf,
    /// The files it was given or writes, with what they are: its output, the DBC written for it.
    written: Vec<(String, PathBuf)>,
}

/// How long the ECU's process group has to end after SIGTERM before SIGKILL.
const ECU_GRACE: std::time::Duration = std::time::Duration::from_secs(2);

/// At most this much of the end of the ECU's output goes into the report.
const ECU_OUTPUT_KEPT: u64 = 64 * 1024;

/// Lines of the end of the ECU's output in a one-line reason.
const ECU_REASON_LINES: usize = 5;

/// What an ended ECU process left.
struct EcuEnded {
    /// The shell's exit status (the command's, or the signal that ended it).
    status: std::process::ExitStatus,
    /// The end of its output (at most `ECU_OUTPUT_KEPT` bytes).
    output: String,
}

impl EcuEnded {
    /// The status and the last lines of the output, for a one-line reason.
    fn reason(&self) -> String {
        let lines: Vec<&str> = self.output.lines().collect();
        let tail = lines[lines.len().saturating_sub(ECU_REASON_LINES)..].join(" | ");
        let cut = if lines.len() > ECU_REASON_LINES {
            format!("last {ECU_REASON_LINES} of {} lines: ", lines.len())
        } else {
            String::new()
        };
        format!("{}; {cut}{tail}", self.status)
    }
}

impl EcuProcess {
    /// Starts `cmd` with the bus in its environment; fails if it ends within its first 0.5 s.
    fn start(
        cmd: &str,
        transport: &TransportArgs,
        profile: &crate::bus::BusProfile,
        work: &std::path::Path,
    ) -> anyhow::Result<Self> {
        use std::os::unix::process::CommandExt;
        let mut written = Vec::new();
        let dbc = if profile.file() == crate::bus::profile::DEFAULT_PROFILE_PATH {
            let path = work.join("rollplant.dbc");
            std::fs::write(&path, crate::can::dbc::EMBEDDED_DBC)?;
            written.push((
                "the DBC given to the ECU as ROLLPLANT_DBC".to_owned(),
                path.clone(),
            ));
            path
        } else {
            PathBuf::from(profile.dbc_file())
        };
        let dbc = std::fs::canonicalize(&dbc).unwrap_or(dbc);
        let output = work.join("ecu-output.txt");
        let log = std::fs::File::create(&output)
            .with_context(|| format!("cannot create {}", output.display()))?;
        let child = std::process::Command::new("sh")
            .args(["-c", cmd])
            .process_group(0)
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
        written.push(("what the ECU process printed".to_owned(), output.clone()));
        let mut p = Self {
            child,
            output,
            written,
        };
        std::thread::sleep(std::time::Duration::from_millis(500));
        if p.exited().is_some() {
            anyhow::bail!("the ECU `{cmd}` ended at start ({})", p.stop().reason());
        }
        Ok(p)
    }

    /// Its exit status, if the shell has ended.
    fn exited(&mut self) -> Option<std::process::ExitStatus> {
        self.child.try_wait().ok().flatten()
    }

    /// Ends its whole process group (SIGTERM, then SIGKILL after `ECU_GRACE`), so that no
    /// process it started outlives the suite, and returns its status and output.
    fn stop(mut self) -> EcuEnded {
        use nix::sys::signal::{Signal, killpg};
        let group = nix::unistd::Pid::from_raw(self.child.id() as i32);
        let _ = killpg(group, Signal::SIGTERM);
        let deadline = Instant::now() + ECU_GRACE;
        let gone = |p: &mut Self| {
            // The shell is reaped first: a zombie still counts as a member of the group.
            p.exited().is_some() && killpg(group, None).is_err()
        };
        while !gone(&mut self) && Instant::now() < deadline {
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        let _ = killpg(group, Signal::SIGKILL);
        let status = self.child.wait().unwrap_or_default();
        EcuEnded {
            status,
            output: tail_of(&self.output, ECU_OUTPUT_KEPT),
        }
    }
}

/// The last `max` bytes of the file at `path` (its start cut at a line break, and said so).
fn tail_of(path: &std::path::Path, max: u64) -> String {
    use std::io::{Read, Seek, SeekFrom};
    let Ok(mut f) = std::fs::File::open(path) else {
        return String::new();
    };
    let len = f.metadata().map_or(0, |m| m.len());
    let from = len.saturating_sub(max);
    let mut bytes = Vec::new();
    if f.seek(SeekFrom::Start(from)).is_err() || f.read_to_end(&mut bytes).is_err() {
        return String::new();
    }
    let text = String::from_utf8_lossy(&bytes);
    if from == 0 {
        return text.into_owned();
    }
    let rest = text.split_once('\n').map_or(&*text, |(_, r)| r);
    format!("({from} bytes of output before this cut)\n{rest}")
}

/// `rollplant test`: the reports written, the results printed; exit status 1 when a case
/// failed, 2 when the suite could not run.
pub(super) fn command(a: TestArgs) -> anyhow::Result<()> {
    if let Some(TestCommand::Merge(m)) = a.command {
        return merge::command(m);
    }
    let Campaign { report, written } = run_campaign(&a).map_err(|e| e.context(SuiteNotRun))?;
    let to = output::Outputs {
        junit: a.junit.as_deref(),
        html: a.report.as_deref(),
        json_out: a.json_out.as_deref(),
        json: a.json,
    };
    output::publish(&report, &to, written)
}
