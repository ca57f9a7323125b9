//! `rollplant run`: the plant against a bus in real time, until Ctrl-C or a set duration.

use super::bus_loop::{BusErrors, LogRecord, PlantOnBus};
use super::core::{Plant, PlantCounters};
use crate::bus::BusProfile;
use crate::bus::profile::BusArgs;
use crate::bus::supervision::RejectKind;
use crate::can::candump::{CandumpWriter, Direction, LogRecord as CandumpRecord};
use crate::can::transport::{Counters, IdFilter, Outages, TransportArgs};
use crate::can::{CanId, Frame};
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
use std::sync::atomic::{AtomicBool, Ordering};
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
    /// Take faults to inject over the bus (FAULT_CTRL, 0x110), from a test campaign or script
    /// in another process; without it the plant refuses and counts them.
    #[arg(long)]
    pub allow_fault_injection: bool,
    /// Real-time set-up.
    #[command(flatten)]
    pub rt: RtArgs,
    /// Recording and streaming (MCAP, Foxglove, PlotJuggler).
    #[command(flatten)]
    pub live: crate::live::LiveArgs,
    /// Puts the loop's releases on a phase grid of CLOCK_MONOTONIC (see
    /// [`LoopConfig::phase_anchor_ns`]): set by `rollplant bench`, not on the command line.
    #[arg(skip)]
    pub phase_anchor_ns: Option<u64>,
    /// Faults to inject (`rollplant test`), not on the command line.
    #[arg(skip)]
    pub inject: Option<super::inject::Injector>,
}

/// What `rollplant run` reports when it stops; `run --json` prints it as one JSON object.
///
/// Its keys: the loop's `ticks`, `overruns`, `caught_up_steps`, `skipped_releases`,
/// `reanchors`, `max_model_lag_s`, `model_time_s`, `wall_time_s`, percentiles and `stalls`
/// (`count`, and the `longest` with `end_s` and `gap_ms`: the loop's own stalls; from
/// [`LoopTiming`], at the top level); `frames_in`, `frames_out` and `timeouts` as
/// `[message, count]` pairs, `rejected` as `[kind, count]` pairs, `error_frames`, `rx_drops`,
/// `faults_seen`, the transport's counters under `transport` (`malformed`, `ignored`,
/// `queue_full_drops`, `rx_overflow_drops` (frames the kernel dropped on the plant's full
/// receive queue), `rx_buffer_bytes`, ...), the loop's transport call errors under `bus_errors`
/// (`send`, `recv`), `log_dropped`, `bus_conflicts` as `[message, count]` pairs, `outages`
/// (`count`, `total_s`, `longest_s`, `ongoing`, `frames_not_sent`, `reopen_failures`),
/// `fault_ctrl` (`applied`, `refused`, `invalid`: the FAULT_CTRL frames read) and
/// `log_errors` (one line per log that could not be written).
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
    /// Frames lost before the plant read them: the kernel's receive-queue drops
    /// (`transport.rx_overflow_drops`, SO_RXQ_OVFL) plus the virtual bus's queue overruns. The
    /// plant's losses, never counted as the ECU's counter jumps.
    pub rx_drops: u64,
    /// Transport counters.
    pub transport: Counters,
    /// Transport call errors.
    pub bus_errors: BusErrors,
    /// Log records dropped because the logging thread fell behind.
    pub log_dropped: u64,
    /// What the recorders and streams wrote and dropped.
    pub live: crate::live::LiveSummary,
    /// Frames another node sent on the plant's output IDs, per output message (BusConflict).
    pub bus_conflicts: Vec<(String, u64)>,
    /// Times the bus was lost (interface gone, down, bus-off) and for how long (BusLost).
    pub outages: Outages,
    /// What became of the FAULT_CTRL frames read (refused without `--allow-fault-injection`).
    pub fault_ctrl: super::FaultCtrlCounts,
    /// Logs that could not be written, one line each (LogWriteError): those logs are
    /// incomplete, and `rollplant run` exits with status 4.
    pub log_errors: Vec<String>,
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
            rx_drops: transport.rx_overflow_drops + transport.rx_overruns,
            transport,
            bus_errors,
            log_dropped,
            live: Default::default(),
            bus_conflicts: Vec::new(),
            outages: Outages::default(),
            fault_ctrl: c.fault_ctrl,
            log_errors: Vec::new(),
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
             frames in     {} (bus: {} in, {} ignored, {} malformed; {} held until their counter advanced)\n\
             rx drops      {} (the kernel's full receive queue, receive buffer {} bytes; {} virtual-queue overruns): the plant's losses, not the ECU's\n\
             rejected      {}\nframes out    {} (bus: {} out, {} queue-full drops, {} send errors)\n\
             error frames  {}\ntimeouts      {}\nfaults seen   {}\nbus conflicts {} (frames from another node on the plant's output IDs)\n\
             bus outages   {}\nfault control {} applied, {} refused (the plant takes them with --allow-fault-injection), {} invalid\nlog records dropped {}\n",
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
            t.rx_overflow_drops,
            t.rx_buffer_bytes,
            t.rx_overruns,
            list(&self.rejected),
            list(&self.frames_out),
            t.frames_out,
            t.queue_full_drops,
            self.bus_errors.send,
            self.error_frames,
            list(&self.timeouts),
            self.faults_seen,
            list(&self.bus_conflicts),
            self.outages.text(),
            self.fault_ctrl.applied,
            self.fault_ctrl.refused,
            self.fault_ctrl.invalid,
            self.log_dropped,
        ) + &self.live.text()
            + &self
                .log_errors
                .iter()
                .map(|e| format!("LOG INCOMPLETE: {e}\n"))
                .collect::<String>()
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

/// The IDs the plant reads: its profile's input messages, and FAULT_CTRL unless the profile
/// uses its identifier.
pub fn command_filter(profile: &BusProfile) -> IdFilter {
    let ids: Vec<_> = profile
        .inputs()
        .iter()
        .map(|m| m.id())
        .chain(fault_ctrl(profile))
        .collect();
    IdFilter::only(&ids)
}

fn fault_ctrl(profile: &BusProfile) -> Option<crate::can::CanId> {
    super::fault_ctrl::fault_ctrl_free(profile).then(super::fault_ctrl::fault_ctrl_id)
}

/// The plant's filter: its input IDs (the commands it reads) and its output IDs (a frame on one
/// of those that the plant did not send is a bus conflict; the transports never return the
/// plant's own frames).
pub fn plant_filter(profile: &BusProfile) -> IdFilter {
    let ids: Vec<_> = profile
        .inputs()
        .iter()
        .chain(profile.outputs())
        .map(|m| m.id())
        .chain(fault_ctrl(profile))
        .collect();
    IdFilter::only(&ids)
}

/// One log file the logging thread writes, with its path for the warnings.
struct LogFile<W> {
    path: PathBuf,
    out: W,
}

type CsvLog = LogFile<std::io::BufWriter<std::fs::File>>;
type CandumpLog = LogFile<CandumpWriter<std::io::BufWriter<std::fs::File>>>;

/// Writes what the loop logs: CSV of the state, candump of the frames. Runs on the logging thread.
///
/// A log that cannot be written is warned about at once (stderr), closed and left alone for the
/// rest of the run, and `log_failed` tells the loop (LogWriteError); the other logs go on.
struct Recorder {
    csv: Option<CsvLog>,
    candump: Option<CandumpLog>,
    interface: String,
    /// CLOCK_REALTIME minus CLOCK_MONOTONIC at start, ns: candump logs carry wall-clock times.
    realtime_offset_ns: i128,
    /// What failed, one line per log.
    failed: Vec<String>,
    log_failed: Arc<AtomicBool>,
    live: Option<crate::live::Live>,
    profile: Arc<BusProfile>,
    /// Output IDs another node was warned about (each once).
    conflicts_warned: Vec<CanId>,
    fault_ctrl_refusal_warned: bool,
    fault_ctrl_invalid_warned: u32,
}

/// Invalid FAULT_CTRL frames the logging thread warns about, one line each.
const FAULT_CTRL_WARNINGS: u32 = 10;

fn create(path: &PathBuf) -> anyhow::Result<CsvLog> {
    Ok(LogFile {
        path: path.clone(),
        out: std::io::BufWriter::new(
            std::fs::File::create(path)
                .with_context(|| format!("cannot create {}", path.display()))?,
        ),
    })
}

impl Recorder {
    /// A log failed: warn now, note it, tell the loop.
    fn fail(&mut self, what: &str, path: &std::path::Path, e: &std::io::Error) {
        let line = format!("{what} log {}: {e}", path.display());
        eprintln!(
            "warning: writing the {line}; the run goes on without that log (it is incomplete)"
        );
        self.failed.push(line);
        self.log_failed.store(true, Ordering::Relaxed);
    }

    fn warn_conflict(&mut self, frame: &Frame) {
        let id = frame.can_id();
        if self.conflicts_warned.contains(&id) {
            return;
        }
        self.conflicts_warned.push(id);
        let name = self
            .profile
            .outputs()
            .iter()
            .find(|m| m.id() == id)
            .map_or("?", |m| m.name());
        eprintln!(
            "warning: another node sends 0x{id} {name}, one of this plant's outputs (a second plant?)"
        );
    }

    /// Warns about a FAULT_CTRL frame the plant did not take: a refusal once, each invalid frame
    /// up to [`FAULT_CTRL_WARNINGS`] (the summary counts them all).
    fn warn_fault_ctrl(&mut self, why: super::FaultCtrlRejected) {
        match why {
            super::FaultCtrlRejected::NotAllowed if !self.fault_ctrl_refusal_warned => {
                self.fault_ctrl_refusal_warned = true;
                eprintln!(
                    "warning: FAULT_CTRL refused (and counted): this plant takes faults over the \
                     bus only when started with --allow-fault-injection"
                );
            }
            super::FaultCtrlRejected::NotAllowed => {}
            super::FaultCtrlRejected::Invalid(e) => {
                self.fault_ctrl_invalid_warned += 1;
                match self.fault_ctrl_invalid_warned {
                    n if n < FAULT_CTRL_WARNINGS => {
                        eprintln!("warning: a FAULT_CTRL frame was not taken: {e}")
                    }
                    FAULT_CTRL_WARNINGS => eprintln!(
                        "warning: a FAULT_CTRL frame was not taken: {e} (further ones are only \
                         counted)"
                    ),
                    _ => {}
                }
            }
        }
    }

    fn consume(&mut self, record: LogRecord) {
        if let LogRecord::Conflict(_, frame) = record {
            self.warn_conflict(&frame);
            return;
        }
        if let LogRecord::FaultCtrlRejected(_, why) = record {
            self.warn_fault_ctrl(why);
            return;
        }
        if let (Some(live), Some(r)) = (&mut self.live, live_record(&record)) {
            live.consume(r);
        }
        match record {
            LogRecord::Tick(t) => {
                if let Some(w) = &mut self.csv {
                    let sample = Sample {
                        time: t.model_time_s,
                        out: t.out,
                    };
                    if let Err(e) = write_csv_row(&mut w.out, &sample) {
                        let w = self.csv.take().expect("csv log");
                        self.fail("CSV", &w.path, &e);
                    }
                }
            }
            LogRecord::FrameIn(ns, frame) | LogRecord::FrameOut(ns, frame) => {
                if let Some(w) = &mut self.candump {
                    let direction = if matches!(record, LogRecord::FrameIn(..)) {
                        Direction::Received
                    } else {
                        Direction::Transmitted
                    };
                    let timestamp_ns = (i128::from(ns) + self.realtime_offset_ns).max(0) as u64;
                    if let Err(e) = w.out.write_record(&CandumpRecord {
                        timestamp_ns,
                        interface: self.interface.clone(),
                        frame,
                        direction: Some(direction),
                    }) {
                        let w = self.candump.take().expect("candump log");
                        self.fail("candump", &w.path, &e);
                    }
                }
            }
            LogRecord::Conflict(..) | LogRecord::FaultCtrlRejected(..) => {}
        }
    }

    /// Flushes the logs that are still open; a flush that fails counts as a failed log.
    fn flush(&mut self) {
        if let Some(mut w) = self.csv.take()
            && let Err(e) = w.out.flush()
        {
            self.fail("CSV", &w.path, &e);
        }
        if let Some(w) = self.candump.take()
            && let Err(e) = w.out.into_inner().and_then(|mut b| b.flush())
        {
            self.fail("candump", &w.path, &e);
        }
    }
}

fn live_record(record: &LogRecord) -> Option<crate::live::LiveRecord> {
    use crate::live::{LiveRecord, LiveSample};
    Some(match *record {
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
        LogRecord::Conflict(..) | LogRecord::FaultCtrlRejected(..) => return None,
    })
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
        args.config.as_deref(),
        args.vehicle.as_deref(),
        args.speed_kmh,
        args.bar,
    )?;
    if args.allow_fault_injection {
        plant.allow_fault_injection().map_err(anyhow::Error::msg)?;
    }
    if let Some(inject) = &args.inject {
        plant.inject(inject.clone());
    }
    let period_ns = (plant_period(&plant) * 1e9).round() as u64;
    let releases = match args.duration {
        Some(d) if d.is_finite() && d > 0.0 => Some((d * 1e9 / period_ns as f64).round() as u64),
        Some(d) => bail!("--duration {d} s must be a positive number of seconds"),
        None => None,
    };
    let bus = args.transport.open_reconnecting(&plant_filter(&profile))?;
    let interface = args
        .transport
        .channel
        .clone()
        .unwrap_or_else(|| args.transport.interface.to_string());
    // Measured as the transports measure theirs: the closest of three bracketed reads, so a
    // preemption between the two clocks' reads cannot shift every logged time by its length.
    let realtime_offset_ns = crate::can::transport::ArrivalClock::new().offset_ns();
    let log_failed = Arc::new(AtomicBool::new(false));
    let live = crate::live::Live::start(
        &args.live,
        &profile,
        plant.vehicle().params(),
        plant_period(&plant),
        realtime_offset_ns,
        Arc::clone(&log_failed),
    )?;
    let live_setup = live.as_ref().map(|l| l.describe()).unwrap_or_default();
    let mut recorder = Recorder {
        csv: args.csv.as_ref().map(create).transpose()?,
        candump: args
            .candump
            .as_ref()
            .map(create)
            .transpose()?
            .map(|f| LogFile {
                path: f.path,
                out: CandumpWriter::new(f.out),
            }),
        interface: interface.clone(),
        realtime_offset_ns,
        failed: Vec::new(),
        log_failed: Arc::clone(&log_failed),
        live,
        profile: Arc::clone(&profile),
        conflicts_warned: Vec::new(),
        fault_ctrl_refusal_warned: false,
        fault_ctrl_invalid_warned: 0,
    };
    if let Some(w) = &mut recorder.csv
        && let Err(e) = writeln!(w.out, "{}", csv_header())
    {
        let w = recorder.csv.take().expect("csv log");
        recorder.fail("CSV", &w.path, &e);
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
        phase_anchor_ns: args.phase_anchor_ns,
        ..LoopConfig::default()
    };
    let mut handler = PlantOnBus::new(plant, bus);
    handler.log_failed = log_failed;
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
    rec.flush();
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
    summary.bus_conflicts = h.conflicts();
    summary.outages = h.bus.outages();
    summary.live = live.unwrap_or_default();
    summary.log_errors = std::mem::take(&mut rec.failed);
    summary.log_errors.extend(summary.live.failures());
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
