//! The rollplant command line: parses arguments, wires the rooms together, nothing else.

use anyhow::{Context, bail};
use clap::{Parser, Subcommand};
use rollplant::maneuver::SteeringRule;
use rollplant::model::{BarMode, Vehicle, VehicleParams};
use rollplant::report;
use rollplant::sim::{SimSettings, Summary, simulate};
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "rollplant",
    version,
    about = "Real-time HIL vehicle plant: roll, wheel loads and stabilizer bars"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a steering rule offline, faster than real time, and summarise it.
    Simulate(SimulateArgs),
    /// The paper's four cases beside its figures, with plots like its Figures 6-11.
    Reproduce(ReproduceArgs),
    /// Know the vehicle: its modes, steady-state cornering and closed-form checks.
    Analyze(AnalyzeArgs),
    /// Run the plant against a CAN bus in real time (Ctrl-C stops it at a tick boundary).
    Run(rollplant::plant::RunArgs),
    /// Replay a log recorded by `run --candump` in lockstep and check the outputs, bit for bit.
    Replay(ReplayArgs),
    /// Measure the real-time loop (model and virtual bus) against cyclictest.
    Jitter(rollplant::tools::jitter::JitterArgs),
    /// Play the ECU against a running plant: PLANT_CTRL, STEER_CMD along a rule, optionally the
    /// active-bar PID; report the run, the round-trip latency and the loop's timing.
    Ecu(rollplant::bench::EcuArgs),
    /// Plant and ECU together (vcan0 if it exists, else the in-process virtual bus).
    Bench(rollplant::bench::BenchArgs),
    /// Bus profiles: check how a profile maps the plant onto its DBC.
    #[command(subcommand)]
    Bus(BusCommand),
    /// Run a test campaign against an ECU: the suite's cases with their injected faults, each
    /// judged on its expectations. Exit status 0 when every case passes, 1 when any fails, 2
    /// when the suite could not run.
    Test(rollplant::campaign::TestArgs),
}

#[derive(Subcommand)]
enum BusCommand {
    /// Load a bus profile and its DBC and print, for each mapped quantity, message, ID,
    /// signal, byte order, range, resolution and period; fail on what a run would trip over.
    Check {
        /// The profile (TOML), e.g. hil-config/bus/rollplant.toml.
        profile: PathBuf,
    },
    /// List the quantities a profile can map (with their numbers, FAULT_CTRL's Target for the
    /// signal faults) and the fault kinds (with FAULT_CTRL's Kind codes).
    Quantities,
}

#[derive(clap::Args)]
struct ModelArgs {
    /// Vehicle parameter file (default: the shipped hil-config/vehicle.toml).
    #[arg(long, value_name = "FILE")]
    vehicle: Option<String>,
    /// Integration step, s.
    #[arg(long, default_value_t = 0.001, value_name = "S")]
    dt: f64,
}

impl ModelArgs {
    fn vehicle(&self) -> anyhow::Result<Vehicle> {
        Ok(Vehicle::new(load_vehicle(
            self.vehicle.as_deref(),
            self.dt,
        )?))
    }
}

/// The shipped paper reading's name in reports.
const DEFAULT_VEHICLE: &str = "hil-config/vehicle.toml";

/// The shipped physical-bar vehicle's name in reports.
const PHYSICAL_VEHICLE: &str = "hil-config/vehicle-physical.toml";

/// The vehicle file at `path` (default: the embedded paper reading), refused if RK4 cannot
/// step it at `dt`.
fn load_vehicle(path: Option<&str>, dt: f64) -> anyhow::Result<VehicleParams> {
    if !(1e-5..=0.01).contains(&dt) {
        bail!("--dt {dt} s is outside [0.00001, 0.01] s");
    }
    Ok(match path {
        Some(path) => rollplant::config::load_vehicle_for_step(path, dt)?,
        None => {
            let p = VehicleParams::paper();
            rollplant::config::check_steppable(DEFAULT_VEHICLE, &p, dt)?;
            p
        }
    })
}

#[derive(clap::Args)]
struct SimulateArgs {
    /// A named steering rule (paper-fig5, step-steer, slowly-increasing-steer, sine-with-dwell,
    /// fishhook, j-turn) or a CSV file `time_s,road_wheel_angle_deg`.
    #[arg(long, value_name = "NAME|FILE")]
    maneuver: String,
    /// Speed, km/h (default: the rule's, else 60).
    #[arg(long, value_name = "V")]
    speed_kmh: Option<f64>,
    /// Stabilizer bar.
    #[arg(long, value_enum, default_value = "passive")]
    bar: BarMode,
    /// Simulated time, s (default: the rule's).
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// Let the car coast instead of holding its speed.
    #[arg(long)]
    coast: bool,
    /// Write the time series as CSV.
    #[arg(long, value_name = "FILE")]
    csv: Option<PathBuf>,
    /// Write plots (.svg or .png).
    #[arg(long, value_name = "FILE")]
    plot: Option<PathBuf>,
    /// Write the frames the plant would have published, as a candump log (interface vcan0,
    /// times from 0 s).
    #[arg(long, value_name = "FILE")]
    candump: Option<PathBuf>,
    /// Record the run as an MCAP file, as `run --mcap` does (times from 0 s).
    #[arg(long, value_name = "FILE")]
    mcap: Option<PathBuf>,
    /// Sample rate of the MCAP recording, Hz; it must divide 1 / --dt.
    #[arg(long, value_name = "HZ", default_value_t = 100.0)]
    foxglove_rate: f64,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    model: ModelArgs,
    /// The bus profile for --candump and --mcap.
    #[command(flatten)]
    bus: rollplant::bus::profile::BusArgs,
}

#[derive(clap::Args)]
struct ReproduceArgs {
    /// Folder for the figures, the table and the JSON.
    #[arg(long, default_value = "out/reproduce", value_name = "DIR")]
    out: PathBuf,
    /// Print the cases as JSON.
    #[arg(long)]
    json: bool,
    /// Simulated time per case, s.
    #[arg(long, default_value_t = 8.0, value_name = "S")]
    duration: f64,
    #[command(flatten)]
    model: ModelArgs,
}

#[derive(clap::Args)]
struct AnalyzeArgs {
    /// Speed, km/h.
    #[arg(long, default_value_t = 75.0, value_name = "V")]
    speed_kmh: f64,
    /// Stabilizer bar (the cornering is also given without one).
    #[arg(long, value_enum, default_value = "passive")]
    bar: BarMode,
    /// Vehicle parameter file; repeat for several (default: the two shipped files,
    /// hil-config/vehicle.toml and hil-config/vehicle-physical.toml).
    #[arg(long, value_name = "FILE")]
    vehicle: Vec<String>,
    /// Integration step the RK4 stability is judged at, s.
    #[arg(long, default_value_t = 0.001, value_name = "S")]
    dt: f64,
    /// Print the analysis as JSON.
    #[arg(long)]
    json: bool,
    /// Folder for the plots (roll and wheel loads against lateral acceleration, handling
    /// diagram).
    #[arg(long, value_name = "DIR")]
    plot: Option<PathBuf>,
}

#[derive(clap::Args)]
struct ReplayArgs {
    /// The candump log (from `rollplant run --candump`).
    #[arg(long, value_name = "FILE")]
    log: PathBuf,
    /// Plant settings file the run used (default: the shipped one).
    #[arg(long, value_name = "FILE")]
    config: Option<String>,
    /// Vehicle parameter file the run used (default: the shipped one).
    #[arg(long, value_name = "FILE")]
    vehicle: Option<String>,
    /// Start speed the run used, km/h.
    #[arg(long, value_name = "V")]
    speed_kmh: Option<f64>,
    /// Bar mode the run started with.
    #[arg(long, value_enum)]
    bar: Option<BarMode>,
    /// The run took faults over the bus (`run --allow-fault-injection`): replay its
    /// FAULT_CTRL frames too.
    #[arg(long)]
    allow_fault_injection: bool,
    /// The bus profile the run used.
    #[command(flatten)]
    bus: rollplant::bus::profile::BusArgs,
}

/// A run that ended in a rollover: reported (summary, JSON) and then the exit status 3, so that
/// a script tells it from a run that completed (0) and one that could not run (1).
#[derive(Debug, thiserror::Error)]
#[error("rolled over at {0:.3} s")]
struct RolledOver(f64);

/// The exit status of a run that rolled over.
const EXIT_ROLLED_OVER: u8 = 3;

/// A run whose logs could not all be written: it ran to its end and printed its summary, but a
/// log (CSV, candump, MCAP) is incomplete; exit status 4.
#[derive(Debug, thiserror::Error)]
#[error("the run is complete but {0}")]
struct LogIncomplete(String);

/// The exit status of a run with an incomplete log.
const EXIT_LOG_INCOMPLETE: u8 = 4;

/// A campaign that ran and had failing cases: exit status 1.
#[derive(Debug, thiserror::Error)]
#[error("{0} of {1} cases failed")]
struct CasesFailed(usize, usize);

/// A campaign that could not run (bad suite, no bus, ...): exit status 2.
#[derive(Debug, thiserror::Error)]
#[error("the suite could not run")]
struct SuiteNotRun;

/// The exit status of a campaign that could not run.
const EXIT_SUITE_NOT_RUN: u8 = 2;

fn main() -> std::process::ExitCode {
    match run_cli() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", error_text(&e));
            if e.downcast_ref::<RolledOver>().is_some() {
                std::process::ExitCode::from(EXIT_ROLLED_OVER)
            } else if e.downcast_ref::<LogIncomplete>().is_some() {
                std::process::ExitCode::from(EXIT_LOG_INCOMPLETE)
            } else if e.downcast_ref::<SuiteNotRun>().is_some() {
                std::process::ExitCode::from(EXIT_SUITE_NOT_RUN)
            } else {
                std::process::ExitCode::FAILURE
            }
        }
    }
}

/// The error and its causes on one line, each cause once (many messages already quote theirs).
fn error_text(e: &anyhow::Error) -> String {
    let mut text = e.to_string();
    for cause in e.chain().skip(1) {
        let cause = cause.to_string();
        if !text.contains(&cause) {
            text = format!("{text}: {cause}");
        }
    }
    text
}

fn run_cli() -> anyhow::Result<()> {
    // Die quietly on a closed pipe (`rollplant ... | head`), as command-line tools do.
    // SAFETY: setting a signal disposition at start-up, before any thread exists.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    match Cli::parse().command {
        Command::Simulate(a) => simulate_cmd(a),
        Command::Reproduce(a) => reproduce_cmd(a),
        Command::Analyze(a) => analyze_cmd(a),
        Command::Run(a) => run_cmd(a),
        Command::Replay(a) => replay_cmd(a),
        Command::Jitter(a) => {
            let stop = rollplant::rt::stop_on_ctrl_c()?;
            rollplant::tools::jitter::run(&a, rollplant::tools::virtual_bench_workload()?, stop)?;
            Ok(())
        }
        Command::Ecu(a) if a.role == rollplant::bench::EcuRole::Controller => {
            let stop = rollplant::rt::stop_on_ctrl_c()?;
            let counts = rollplant::bench::run_controller(&a, stop, |s| eprintln!("{s}"))?;
            if a.play.json {
                println!("{}", serde_json::to_string_pretty(&counts)?);
            } else {
                println!(
                    "controller: {} ROLL_STATE read ({} bad), {} ABAR_CMD sent ({} send errors), \
                     fail-safe {} times, max torque {:.1} N m",
                    counts.roll_frames,
                    counts.bad_frames,
                    counts.abar_sent,
                    counts.send_errors,
                    counts.fail_safe_entries,
                    counts.max_torque_nm
                );
            }
            Ok(())
        }
        Command::Ecu(a) => {
            let stop = rollplant::rt::stop_on_ctrl_c()?;
            let r = rollplant::bench::run_ecu(&a, stop, |s| eprintln!("{s}"))?;
            r.print(a.play.json)?;
            incomplete(r.complete, r.plant_lost_at_s)?;
            Ok(())
        }
        Command::Bus(BusCommand::Check { profile }) => {
            let p = rollplant::bus::BusProfile::load(Some(&profile))?;
            print!("{}", p.report());
            Ok(())
        }
        Command::Bus(BusCommand::Quantities) => {
            print!("{}", rollplant::plant::fault_ctrl::catalogue_text());
            Ok(())
        }
        Command::Test(a) => test_cmd(a),
        Command::Bench(a) => {
            let stop = rollplant::rt::stop_on_ctrl_c()?;
            let r = rollplant::bench::run_bench(&a, stop, |s| eprintln!("{s}"))?;
            if a.play.json {
                println!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                print!("{}", r.text());
            }
            incomplete(r.ecu.complete, r.ecu.plant_lost_at_s)?;
            Ok(())
        }
    }
}

fn test_cmd(a: rollplant::campaign::TestArgs) -> anyhow::Result<()> {
    let report = rollplant::campaign::run_campaign(&a).map_err(|e| e.context(SuiteNotRun))?;
    if let Some(path) = &a.junit {
        let xml = rollplant::campaign::junit::junit_xml(&report)?;
        std::fs::write(path, xml)
            .with_context(|| format!("cannot write {}", path.display()))
            .map_err(|e| e.context(SuiteNotRun))?;
    }
    if let Some(dir) = &a.report {
        rollplant::campaign::html::write_report(&report, dir)
            .map_err(|e| e.context(SuiteNotRun))?;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", report.text());
    }
    if report.failed > 0 {
        return Err(CasesFailed(report.failed, report.cases.len()).into());
    }
    Ok(())
}

/// A run that did not reach its duration is never a success: the error says whether the plant
/// was lost, and when.
fn incomplete(complete: bool, lost_at_s: Option<f64>) -> anyhow::Result<()> {
    match (complete, lost_at_s) {
        (true, _) => Ok(()),
        (false, Some(t)) => bail!("plant lost at {t:.3} s: the run did not reach its duration"),
        (false, None) => bail!("the run did not reach its duration"),
    }
}

fn check_duration(d: f64) -> anyhow::Result<f64> {
    if !(d > 0.0 && d <= 3600.0) {
        bail!("--duration {d} s is outside (0, 3600] s");
    }
    Ok(d)
}

fn simulate_cmd(a: SimulateArgs) -> anyhow::Result<()> {
    let vehicle = a.model.vehicle()?;
    let rule = SteeringRule::load(&a.maneuver)?;
    let speed_kmh = a.speed_kmh.or(rule.speed_kmh).unwrap_or(60.0);
    if !(1.0..=250.0).contains(&speed_kmh) {
        bail!("--speed-kmh {speed_kmh} is outside [1, 250] km/h");
    }
    let settings = SimSettings {
        speed: speed_kmh / 3.6,
        bar_mode: a.bar,
        hold_speed: !a.coast,
        dt: a.model.dt,
        duration: check_duration(a.duration.unwrap_or(rule.duration_s))?,
    };
    let started = std::time::Instant::now();
    let (samples, _) = simulate(&vehicle, &rule, &settings)?;
    let wall = started.elapsed().as_secs_f64();
    let summary = Summary::of_vehicle(&samples, vehicle.params().body.rollover_roll_rad);
    if let Some(path) = &a.csv {
        let file = std::fs::File::create(path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        report::write_csv(&mut std::io::BufWriter::new(file), &samples)?;
    }
    if let Some(path) = &a.plot {
        report::plot_panels(path, &report::run_panels(&[(rule.name.as_str(), &samples)]))?;
    }
    if let Some(path) = &a.candump {
        write_candump(path, &vehicle, &a.bus.load()?, &samples, settings.dt)?;
    }
    if let Some(path) = &a.mcap {
        let profile = std::sync::Arc::new(a.bus.load()?);
        let frames = rollplant::plant::offline_frames(&vehicle, &profile, &samples, settings.dt);
        let inputs = rollplant::model::Inputs::new(settings.bar_mode, settings.speed);
        rollplant::live::write_offline_mcap(
            path,
            &profile,
            (a.foxglove_rate, settings.dt),
            vehicle.params(),
            &samples,
            inputs,
            &frames,
        )?;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!(
            "{} at {speed_kmh} km/h, {:?} bar, {} s: {}",
            rule.name, settings.bar_mode, settings.duration, rule.label
        );
        print!("{}", report::summary_text(&summary));
        println!(
            "ran {:.0}x faster than real time",
            settings.duration / wall.max(1e-9)
        );
    }
    match summary.rolled_over_at_s {
        Some(t) => Err(RolledOver(t).into()),
        None => Ok(()),
    }
}

fn run_cmd(a: rollplant::plant::RunArgs) -> anyhow::Result<()> {
    let stop = rollplant::rt::stop_on_ctrl_c()?;
    let json = a.json;
    let summary = rollplant::plant::run(&a, stop, |setup| {
        eprintln!("{setup}\nrunning; Ctrl-C stops")
    })?;
    if json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print!("{}", summary.text());
    }
    if !summary.log_errors.is_empty() {
        return Err(LogIncomplete(format!(
            "a log is incomplete: {}",
            summary.log_errors.join("; ")
        ))
        .into());
    }
    Ok(())
}

fn replay_cmd(a: ReplayArgs) -> anyhow::Result<()> {
    let mut plant = rollplant::plant::plant_from(
        std::sync::Arc::new(a.bus.load()?),
        a.config.as_deref(),
        a.vehicle.as_deref(),
        a.speed_kmh,
        a.bar,
    )?;
    if a.allow_fault_injection {
        plant.allow_fault_injection().map_err(anyhow::Error::msg)?;
    }
    let file =
        std::fs::File::open(&a.log).with_context(|| format!("cannot open {}", a.log.display()))?;
    let log = rollplant::can::candump::read_log(std::io::BufReader::new(file))?;
    let r = rollplant::plant::replay(&mut plant, &log)?;
    println!(
        "replayed {} ticks, {} input frames; {} output frames compared, {} differ",
        r.ticks, r.inputs, r.compared, r.mismatch_count
    );
    for (tick, recorded, replayed) in &r.mismatches {
        println!("  tick {tick}: recorded {recorded:?}, replayed {replayed:?}");
    }
    if r.mismatch_count > 0 {
        bail!("the replay does not reproduce the recorded outputs");
    }
    Ok(())
}

fn write_candump(
    path: &std::path::Path,
    vehicle: &Vehicle,
    profile: &rollplant::bus::BusProfile,
    samples: &[rollplant::sim::Sample],
    dt: f64,
) -> anyhow::Result<()> {
    let file =
        std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut w = rollplant::can::candump::CandumpWriter::new(std::io::BufWriter::new(file));
    for (t, frame) in rollplant::plant::offline_frames(vehicle, profile, samples, dt) {
        w.write(t, "vcan0", &frame)?;
    }
    w.into_inner()?;
    Ok(())
}

fn analyze_cmd(a: AnalyzeArgs) -> anyhow::Result<()> {
    if !(1.0..=250.0).contains(&a.speed_kmh) {
        bail!("--speed-kmh {} is outside [1, 250] km/h", a.speed_kmh);
    }
    let vehicles: Vec<(String, VehicleParams)> = if a.vehicle.is_empty() {
        let paper = load_vehicle(None, a.dt)?; // checks --dt's range too
        let physical = VehicleParams::physical();
        rollplant::config::check_steppable(PHYSICAL_VEHICLE, &physical, a.dt)?;
        vec![
            (DEFAULT_VEHICLE.to_string(), paper),
            (PHYSICAL_VEHICLE.to_string(), physical),
        ]
    } else {
        a.vehicle
            .iter()
            .map(|path| Ok((path.clone(), load_vehicle(Some(path), a.dt)?)))
            .collect::<anyhow::Result<_>>()?
    };
    let analyses = vehicles
        .iter()
        .map(|(name, p)| {
            rollplant::analysis::analyze(name, &Vehicle::new(p.clone()), a.speed_kmh, a.bar, a.dt)
        })
        .collect::<Result<Vec<_>, _>>()?;
    let files = match &a.plot {
        Some(dir) => rollplant::analysis::write_plots(&analyses, dir)?,
        None => Vec::new(),
    };
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({ "vehicles": analyses }))?
        );
    } else {
        for analysis in &analyses {
            println!("{}", analysis.text());
        }
        if !files.is_empty() {
            println!(
                "Plots: {}",
                files
                    .iter()
                    .map(|f| f.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }
    Ok(())
}

fn reproduce_cmd(a: ReproduceArgs) -> anyhow::Result<()> {
    let vehicle = a.model.vehicle()?;
    let rule = SteeringRule::load("paper-fig5")?;
    let duration = check_duration(a.duration)?;
    let cases = report::reproduce(&vehicle, &rule, a.model.dt, duration)?;
    // With another vehicle file, the paper reading's table beside it.
    let paper = match &a.model.vehicle {
        Some(_) => Some(report::reproduce(
            &Vehicle::new(load_vehicle(None, a.model.dt)?),
            &rule,
            a.model.dt,
            duration,
        )?),
        None => None,
    };
    let files = report::write_figures(&cases, &a.out)?;
    let table = report::reproduce_table(&cases);
    let json = match &paper {
        Some(p) => serde_json::json!({ "cases": cases, "paper_reading_cases": p }),
        None => serde_json::json!({ "cases": cases }),
    };
    let json = serde_json::to_string_pretty(&json)?;
    std::fs::write(a.out.join("reproduce.md"), &table)?;
    std::fs::write(a.out.join("reproduce.json"), &json)?;
    if a.json {
        println!("{json}");
    } else {
        println!("Steering: {}\n", rule.label);
        if let Some(p) = &paper {
            println!("Paper reading ({DEFAULT_VEHICLE}):\n");
            print!("{}", report::reproduce_table(p));
            println!(
                "\n{}:\n",
                a.model.vehicle.as_deref().unwrap_or(DEFAULT_VEHICLE)
            );
        }
        print!("{table}");
        println!(
            "\nThe 75 km/h loads follow the abstract (the bar raises the minimum load); the results text swaps them once."
        );
        println!(
            "Figures 6-11 and the table: {}",
            files
                .iter()
                .map(|f| f.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    Ok(())
}
