//! `rollplant run`: the plant against a bus in real time, until Ctrl-C or a set duration.

use super::bus_loop::{BusErrors, LogRecord, PlantOnBus};
use super::core::{Plant, PlantCounters};
use crate::bus::BusProfile;
use crate::bus::profile::BusArgs;
use crate::bus::supervision::RejectKind;
use crate::can::candump::{CandumpWriter, Direction, LogRecord as CandumpRecord};
use crate::can::transport::{Counters, IdFilter, TransportArgs};
use crate::config::OverrunSetting;
use crate::model::{BarMode, Vehicle, VehicleParams};
use crate::report::{csv_header, write_csv_row};
use crate::rt::{self, LoopConfig, LoopStats, LoopTiming, OverrunPolicy, Percentiles, RtArgs};
use crate::sim::Sample;
use anyhow::{Context, bail};
use serde::Serialize;
use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

/// Records the logging channel holds: about 4 s of a busy 1 kHz loop.
const LOG_CAPACITY: usize = 32_768;

/// Options of `rollplant run`.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// The bus.
    #[command(flatten)]
    pub transport: TransportArgs,
    /// The bus profile.
    #[command(flatten)]
    pub bus: BusArgs,
    /// Plant settings file (default: the shipped hil-config/plant.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<String>,
    /// Vehicle parameter file (default: the shipped hil-config/vehicle.toml).
    #[arg(long, value_name = "FILE")]
    pub vehicle: Option<String>,
    /// Start speed, km/h (default: the config's).
    #[arg(long, value_name = "V")]
    pub speed_kmh: Option<f64>,
    /// Bar mode at start (default: the config's).
    #[arg(long, value_enum)]
    pub bar: Option<BarMode>,
    /// Stop after this many seconds (default: run until Ctrl-C).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Write the state of every tick as CSV.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Write every frame in (R) and out (T) as a candump log.
    #[arg(long, value_name = "FILE")]
    pub candump: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// Real-time set-up.
    #[command(flatten)]
    pub rt: RtArgs,
    /// Recording and streaming (MCAP, Foxglove, PlotJuggler).
    #[command(flatten)]
    pub live: crate::live::LiveArgs,
}

/// What `rollplant run` reports when it stops; `run --json` prints it as one JSON object.
///
/// Its keys: the loop's `ticks`, `overruns`, `caught_up_steps`, `skipped_releases`,
/// `reanchors`, `max_model_lag_s`, `model_time_s`, `wall_time_s` and percentiles (from
/// [`LoopTiming`], at the top level); `frames_in`, `frames_out` and `timeouts` as
/// `[message, count]` pairs, `rejected` as `[kind, count]` pairs, `error_frames`,
/// `faults_seen`, the transport's counters under `transport` (`malformed`, `ignored`,
/// `queue_full_drops`, ...), the loop's transport call errors under `bus_errors` (`send`,
/// `recv`) and `log_dropped`.
#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    /// The loop's timing (its fields sit at the top level of the JSON).
    #[serde(flatten)]
    pub timing: LoopTiming,
    /// Frames accepted per input message.
    pub frames_in: Vec<(String, u64)>,
    /// Frames rejected per kind.
    pub rejected: Vec<(&'static str, u64)>,
    /// Frames held at start or after a timeout until their counter advanced (not faults).
    pub synchronising: u64,
    /// Frames published per output message.
    pub frames_out: Vec<(String, u64)>,
    /// Error frames reported by the bus.
    pub error_frames: u64,
    /// Timeouts per input message.
    pub timeouts: Vec<(String, u64)>,
    /// Every fault raised.
    pub faults_seen: String,
    /// Transport counters.
    pub transport: Counters,
    /// Transport call errors.
    pub bus_errors: BusErrors,
    /// Log records dropped because the logging thread fell behind.
    pub log_dropped: u64,
    /// What the recorders and streams wrote and dropped.
    pub live: crate::live::LiveSummary,
}

impl RunSummary {
    fn new(
        profile: &BusProfile,
        stats: &LoopStats,
        c: &PlantCounters,
        transport: Counters,
        bus_errors: BusErrors,
        log_dropped: u64,
    ) -> Self {
        let per_input = |f: &dyn Fn(usize) -> u64| {
            profile
                .inputs()
                .iter()
                .enumerate()
                .map(|(k, m)| (m.name().to_owned(), f(k)))
                .collect()
        };
        Self {
            timing: LoopTiming::of(stats),
            frames_in: per_input(&|k| c.rx.accepted(k)),
            rejected: RejectKind::ALL
                .iter()
                .map(|&k| (reject_name(k), c.rx.rejected(k)))
                .collect(),
            synchronising: c.rx.synchronising(),
            frames_out: c.sent.clone(),
            error_frames: c.rx.error_frames(),
            timeouts: per_input(&|k| c.rx.timeouts(k)),
            faults_seen: format!("{:?}", c.faults_seen),
            transport,
            bus_errors,
            log_dropped,
            live: Default::default(),
        }
    }

    /// The summary as text.
    pub fn text(&self) -> String {
        let p = |t: &Percentiles| {
            format!(
                "p50 {:.1}, p99 {:.1}, p99.9 {:.1}, max {:.1} us",
                t.p50, t.p99, t.p999, t.max
            )
        };
        fn list<S: AsRef<str>>(v: &[(S, u64)]) -> String {
            v.iter()
                .map(|(n, c)| format!("{} {c}", n.as_ref()))
                .collect::<Vec<_>>()
                .join(", ")
        }
        let t = &self.transport;
        format!(
            "ticks {} (overruns {}, caught-up steps {}, skipped releases {}, re-anchorings {})\n\
             model time    {:.3} s at wall time {:.3} s (largest lag {:.3} ms)\n\
             lateness      {}\nperiod jitter {}\nstep time     {}\n\
             frames in     {} (bus: {} in, {} ignored, {} malformed; {} held until their counter advanced)\nrejected      {}\nframes out    {} (bus: {} out, {} queue-full drops, {} send errors)\n\
             error frames  {}\ntimeouts      {}\nfaults seen   {}\nlog records dropped {}\n",
            self.timing.ticks,
            self.timing.overruns,
            self.timing.caught_up_steps,
            self.timing.skipped_releases,
            self.timing.reanchors,
            self.timing.model_time_s,
            self.timing.wall_time_s,
            self.timing.max_model_lag_s * 1e3,
            p(&self.timing.lateness_us),
            p(&self.timing.period_jitter_us),
            p(&self.timing.step_us),
            list(&self.frames_in),
            t.frames_in,
            t.ignored,
            t.malformed,
            self.synchronising,
            list(&self.rejected),
            list(&self.frames_out),
            t.frames_out,
            t.queue_full_drops,
            self.bus_errors.send,
            self.error_frames,
            list(&self.timeouts),
            self.faults_seen,
            self.log_dropped,
        ) + &self.live.text()
    }
}

fn reject_name(k: RejectKind) -> &'static str {
    match k {
        RejectKind::UnknownId => "unknown id",
        RejectKind::Flood => "flood",
        RejectKind::WrongDlc => "wrong dlc",
        RejectKind::BadChecksum => "bad checksum",
        RejectKind::CounterJump => "counter jump",
        RejectKind::CounterFrozen => "counter frozen",
        RejectKind::OutOfRange => "out of range",
        RejectKind::Synchronising => "synchronising",
    }
}

/// Builds the plant the options describe, speaking `profile`.
pub fn plant_from(
    profile: Arc<BusProfile>,
    config: Option<&str>,
    vehicle: Option<&str>,
    speed_kmh: Option<f64>,
    bar: Option<BarMode>,
) -> anyhow::Result<Plant> {
    let mut settings = crate::config::load_plant(config)?;
    if let Some(v) = speed_kmh {
        if !(1.0..=200.0).contains(&v) {
            bail!("--speed-kmh {v} is outside [1, 200] km/h");
        }
        settings.speed = v / 3.6;
    }
    if let Some(b) = bar {
        settings.bar_mode = b;
    }
    let params = match vehicle {
        Some(path) => crate::config::load_vehicle_for_step(path, settings.dt)?,
        None => VehicleParams::paper(),
    };
    Ok(Plant::new(Vehicle::new(params), profile, settings))
}

/// The IDs the plant reads: its profile's input messages.
pub fn command_filter(profile: &BusProfile) -> IdFilter {
    let ids: Vec<_> = profile.inputs().iter().map(|m| m.id()).collect();
    IdFilter::only(&ids)
}

/// Writes what the loop logs: CSV of the state, candump of the frames. Runs on the logging thread.
struct Recorder {
    csv: Option<std::io::BufWriter<std::fs::File>>,
    candump: Option<CandumpWriter<std::io::BufWriter<std::fs::File>>>,
    interface: String,
    /// CLOCK_REALTIME minus CLOCK_MONOTONIC at start, ns: candump logs carry wall-clock times.
    realtime_offset_ns: i128,
    failed: Option<String>,
    live: Option<crate::live::Live>,
}

fn create(path: &PathBuf) -> anyhow::Result<std::io::BufWriter<std::fs::File>> {
    Ok(std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?,
    ))
}

impl Recorder {
    fn consume(&mut self, record: LogRecord) {
        if let Some(live) = &mut self.live {
            live.consume(live_record(&record));
        }
        let result = match record {
            LogRecord::Tick(t) => match &mut self.csv {
                Some(w) => write_csv_row(
                    w,
                    &Sample {
                        time: t.model_time_s,
                        out: t.out,
                    },
                ),
                None => Ok(()),
            },
            LogRecord::FrameIn(ns, frame) | LogRecord::FrameOut(ns, frame) => {
                match &mut self.candump {
                    Some(w) => {
                        let direction = if matches!(record, LogRecord::FrameIn(..)) {
                            Direction::Received
                        } else {
                            Direction::Transmitted
                        };
                        let timestamp_ns = (i128::from(ns) + self.realtime_offset_ns).max(0) as u64;
                        w.write_record(&CandumpRecord {
                            timestamp_ns,
                            interface: self.interface.clone(),
                            frame,
                            direction: Some(direction),
                        })
                    }
                    None => Ok(()),
                }
            }
        };
        if let Err(e) = result
            && self.failed.is_none()
        {
            self.failed = Some(e.to_string());
        }
    }
}

fn live_record(record: &LogRecord) -> crate::live::LiveRecord {
    use crate::live::{LiveRecord, LiveSample};
    match *record {
        LogRecord::Tick(t) => LiveRecord::Tick(LiveSample {
            tick: t.tick,
            now_ns: t.now_ns,
            time_s: t.model_time_s,
            out: t.out,
            inputs: t.inputs,
            steer_command: t.steer_command,
            mode: t.mode.code(),
            steer_timed_out: t.steer_timed_out,
            faults: t.faults,
            rejected: t.rejected,
            overrun: t.timing.overrun,
            lateness_ns: t.timing.lateness_ns,
        }),
        LogRecord::FrameIn(ns, f) => LiveRecord::FrameIn(ns, f),
        LogRecord::FrameOut(ns, f) => LiveRecord::FrameOut(ns, f),
    }
}

fn clock_ns(clock: libc::clockid_t) -> i128 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec we pass; both clocks always exist on Linux.
    unsafe { libc::clock_gettime(clock, &mut ts) };
    i128::from(ts.tv_sec) * 1_000_000_000 + i128::from(ts.tv_nsec)
}

/// Runs the plant on the bus in real time until `stop` is set or the duration has passed.
/// `on_setup` gets the real-time set-up report (and the bus name) before the first tick.
pub fn run(
    args: &RunArgs,
    stop: Arc<AtomicBool>,
    on_setup: impl FnOnce(&str),
) -> anyhow::Result<RunSummary> {
    let profile = Arc::new(args.bus.load()?);
    let plant = plant_from(
        Arc::clone(&profile),
        args.config.as_deref(),
        args.vehicle.as_deref(),
        args.speed_kmh,
        args.bar,
    )?;
    let period_ns = (plant_period(&plant) * 1e9).round() as u64;
    let releases = match args.duration {
        Some(d) if d.is_finite() && d > 0.0 => Some((d * 1e9 / period_ns as f64).round() as u64),
        Some(d) => bail!("--duration {d} s must be a positive number of seconds"),
        None => None,
    };
    let bus = args.transport.open(&command_filter(&profile))?;
    let interface = args
        .transport
        .channel
        .clone()
        .unwrap_or_else(|| args.transport.interface.to_string());
    let realtime_offset_ns = clock_ns(libc::CLOCK_REALTIME) - clock_ns(libc::CLOCK_MONOTONIC);
    let live = crate::live::Live::start(
        &args.live,
        &profile,
        plant.vehicle().params(),
        plant_period(&plant),
        realtime_offset_ns,
    )?;
    let live_setup = live.as_ref().map(|l| l.describe()).unwrap_or_default();
    let mut recorder = Recorder {
        csv: args.csv.as_ref().map(create).transpose()?,
        candump: args
            .candump
            .as_ref()
            .map(create)
            .transpose()?
            .map(CandumpWriter::new),
        interface: interface.clone(),
        realtime_offset_ns,
        failed: None,
        live,
    };
    if let Some(w) = &mut recorder.csv {
        writeln!(w, "{}", csv_header())?;
    }
    let recorder = Arc::new(std::sync::Mutex::new(recorder));
    let sink_recorder = Arc::clone(&recorder);
    let (sink, log_thread) = rt::spawn_logger(LOG_CAPACITY, Duration::from_millis(2), move |r| {
        sink_recorder.lock().expect("recorder lock").consume(r)
    })?;
    let config = LoopConfig {
        period_ns,
        releases,
        overrun: overrun_policy(plant.settings().overrun, period_ns),
        ..LoopConfig::default()
    };
    let handler = PlantOnBus::new(plant, bus);
    let (setup, join) = rt::spawn_loop(
        args.rt.options(),
        args.rt.clock(),
        config,
        handler,
        sink,
        stop,
    )?;
    on_setup(&format!(
        "{setup}{live_setup}bus: {} {interface}",
        args.transport.interface
    ));
    let outcome = join
        .join()
        .map_err(|_| anyhow::anyhow!("the loop thread panicked"))??;
    log_thread.join()?;
    let mut rec = recorder.lock().expect("recorder lock");
    if let Some(e) = rec.failed.take() {
        bail!("writing the logs failed: {e}");
    }
    if let Some(w) = rec.csv.as_mut() {
        w.flush()?;
    }
    if let Some(w) = rec.candump.take() {
        w.into_inner()?.flush()?;
    }
    let live = rec.live.take().map(|l| l.finish()).transpose()?;
    let h = &outcome.handler;
    let mut summary = RunSummary::new(
        &profile,
        &outcome.stats,
        &h.plant.counters(),
        h.bus.counters(),
        h.errors,
        outcome.log_dropped,
    );
    summary.live = live.unwrap_or_default();
    Ok(summary)
}

/// The loop's overrun policy for the plant's setting, with its bound in periods of `period_ns`.
pub fn overrun_policy(setting: OverrunSetting, period_ns: u64) -> OverrunPolicy {
    match setting {
        OverrunSetting::Skip => OverrunPolicy::Skip,
        OverrunSetting::CatchUp { max_s } => {
            OverrunPolicy::catch_up_for((max_s * 1e9).round() as u64, period_ns)
        }
    }
}

fn plant_period(plant: &Plant) -> f64 {
    plant.settings().dt
}
