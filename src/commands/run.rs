//! `rollplant run`: the plant against a bus in real time, until Ctrl-C or a set duration, its
//! CSV, candump log and viewers recorded by the logging thread.

use super::LogIncomplete;
use super::args::BusArgs;
use super::args::LiveArgs;
use super::args::RtArgs;
use super::args::TransportArgs;
use super::recorder::{PlantRecorder, RecorderSettings};
use crate::config::plant_from;
use crate::live::LiveSummary;
use crate::model::BarMode;
use crate::model::limits::SPEED_KMH;
use crate::plant::{PlantSummary, RealTimeSettings, plant_filter, realtime};
use anyhow::bail;
use serde::Serialize;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

/// Options of `rollplant run`.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// The bus.
    #[command(flatten)]
    pub transport: TransportArgs,
    /// The bus profile.
    #[command(flatten)]
    pub bus: BusArgs,
    /// The plant's settings and vehicle files.
    #[command(flatten)]
    pub files: super::args::PlantFilesArgs,
    /// The road.
    #[command(flatten)]
    pub road: super::args::RoadArgs,
    /// Start speed, km/h (default: the config's).
    #[arg(long, value_name = "V", help = format!("Start speed, {} (default: the config's)", SPEED_KMH.text()))]
    pub speed_kmh: Option<f64>,
    /// Bar mode at start (default: the config's).
    #[arg(long, value_parser = super::values::bar_mode())]
    pub bar: Option<BarMode>,
    /// Stop after this many seconds (default: run until Ctrl-C).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Write the state of every tick as CSV (the alias is `bench`'s name).
    #[arg(long, value_name = "FILE", visible_alias = "plant-csv")]
    pub csv: Option<PathBuf>,
    /// Write every frame in (R) and out (T) as a candump log, and the run's start settings
    /// beside it as FILE.replay.toml (what `rollplant replay` needs; the alias is `bench`'s
    /// name).
    #[arg(long, value_name = "FILE", visible_alias = "plant-candump")]
    pub candump: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// Take faults to inject over the bus (FAULT_CTRL, 0x110), from a test campaign or script
    /// in another process; without it the plant refuses and counts them.
    #[arg(long)]
    pub allow_fault_injection: bool,
    /// Real-time set-up.
    #[command(flatten)]
    pub rt: RtArgs,
    /// Recording and streaming (MCAP, Foxglove, PlotJuggler).
    #[command(flatten)]
    pub live: LiveArgs,
    /// Puts the loop's releases on a phase grid of CLOCK_MONOTONIC (see
    /// [`crate::rt::LoopConfig::phase_anchor_ns`]): set by `rollplant bench`, not on the command
    /// line.
    #[arg(skip)]
    pub phase_anchor_ns: Option<u64>,
}

/// What `rollplant run` reports when it stops; `run --json` prints it as one JSON object: the
/// plant's [`PlantSummary`] (its keys at the top level), `live` (what the recorders and streams
/// wrote and dropped) and `log_errors` (one line per log that could not be written).
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    /// What the plant counted.
    #[serde(flatten)]
    pub plant: PlantSummary,
    /// What the recorders and streams wrote and dropped.
    pub live: LiveSummary,
    /// Logs that could not be written, one line each (LogWriteError): those logs are
    /// incomplete, and `rollplant run` exits with status 4.
    pub log_errors: Vec<String>,
}

impl std::ops::Deref for RunSummary {
    type Target = PlantSummary;
    fn deref(&self) -> &PlantSummary {
        &self.plant
    }
}

impl RunSummary {
    /// The summary as text.
    pub fn text(&self) -> String {
        self.plant.text()
            + &self.live.text()
            + &self
                .log_errors
                .iter()
                .map(|e| format!("LOG INCOMPLETE: {e}\n"))
                .collect::<String>()
    }
}

/// Runs the plant on the bus in real time until `stop` is set or the duration has passed.
/// `on_setup` gets the real-time set-up report (and the bus name) before the first tick.
pub fn run(
    args: &RunArgs,
    stop: Arc<AtomicBool>,
    on_setup: impl FnOnce(&str),
) -> anyhow::Result<RunSummary> {
    let profile = Arc::new(args.bus.load()?);
    let mut plant = plant_from(
        Arc::clone(&profile),
        args.files.config.as_deref(),
        args.files.vehicle.as_deref(),
        args.road.road.as_deref(),
        args.speed_kmh,
        args.bar,
    )?;
    if args.allow_fault_injection {
        plant.allow_fault_injection().map_err(anyhow::Error::msg)?;
    }
    let period_ns = realtime::period_ns(&plant);
    let releases = match args.duration {
        Some(d) if d.is_finite() && d > 0.0 => Some((d * 1e9 / period_ns as f64).round() as u64),
        Some(d) => bail!("--duration {d} s must be a positive number of seconds"),
        None => None,
    };
    let bus = args
        .transport
        .endpoint()
        .open_reconnecting(&plant_filter(&profile))?;
    let interface = args.transport.endpoint().log_name();
    let logs = RecorderSettings {
        csv: args.csv.clone(),
        candump: args.candump.clone(),
        live: args.live.options(),
    };
    let recorder = PlantRecorder::start(&logs, &plant, &interface)?;
    // What `rollplant replay` needs to set the plant up as this run did, beside a log that is a
    // file (not beside /dev/stdout); without it the log still replays, given the options.
    if let Some(log) = &args.candump
        && std::fs::metadata(log).is_ok_and(|m| m.is_file())
        && let Err(e) = super::sidecar::StartSettings::of(
            &plant,
            args.bus.profile.as_deref(),
            args.files.config.as_deref(),
            args.files.vehicle.as_deref(),
            args.road.road.as_deref(),
            args.speed_kmh,
            args.allow_fault_injection,
        )
        .write_beside(log)
    {
        eprintln!(
            "warning: {e:#}; the run goes on, and replaying its log will need its start \
             settings as options"
        );
    }
    let live_setup = recorder.describe();
    let recorder = Arc::new(Mutex::new(recorder));
    let settings = RealTimeSettings {
        rt: args.rt.options(),
        clock: args.rt.clock(),
        releases,
        phase_anchor_ns: args.phase_anchor_ns,
        stop_at_pause: false,
    };
    let plant = realtime::run(
        plant,
        bus,
        settings,
        PlantRecorder::hook(&recorder),
        stop,
        |setup| {
            on_setup(&format!(
                "{setup}{live_setup}bus: {} {interface}",
                args.transport.interface
            ))
        },
    )?;
    let recorded = recorder.lock().expect("recorder lock").finish()?;
    Ok(RunSummary {
        plant,
        live: recorded.live,
        log_errors: recorded.log_errors,
    })
}

/// The plant's thread: [`run`] until its stop flag.
pub type PlantThread = std::thread::JoinHandle<anyhow::Result<RunSummary>>;

/// Starts the plant (`rollplant run` with `args`) on its own thread until `stop`; returns once
/// its loop runs, with its set-up report. If it fails to start, its error says why.
pub fn start(args: RunArgs, stop: Arc<AtomicBool>) -> anyhow::Result<(String, PlantThread)> {
    realtime::spawn_with_setup(move |on_setup| run(&args, stop, on_setup))
}

/// `rollplant run`: the summary as text or JSON; exit status 4 when a log is incomplete.
pub(super) fn command(a: RunArgs) -> anyhow::Result<()> {
    let stop = crate::rt::stop_on_ctrl_c()?;
    let json = a.json;
    let summary = run(&a, stop, |setup| {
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
