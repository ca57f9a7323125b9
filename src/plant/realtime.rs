//! The plant in real time: its loop on a bus until a stop flag or a set number of releases, a
//! logging thread handing every record to the [`Recorder`] the caller gives it, and what the run
//! counted ([`PlantSummary`]). What is recorded, and where, is the caller's: the plant writes no
//! file and knows no viewer.

use super::bus_loop::{BusErrors, LogRecord, PlantOnBus};
use super::core::{Plant, PlantCounters};
use crate::bus::BusProfile;
use crate::bus::supervision::RejectKind;
use crate::can::transport::{Counters, Outages, Transport};
use crate::rt::{self, LoopConfig, LoopStats, LoopTiming, MonotonicClock, Percentiles, RtOptions};
use anyhow::Context;
use serde::Serialize;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

/// Records the logging channel holds: about 4 s of a busy 1 kHz loop.
const LOG_CAPACITY: usize = 32_768;

/// What the plant counted in a real-time run; `rollplant run --json` prints it, with what its
/// recorders did, as one JSON object.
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
/// `fault_ctrl` (`applied`, `refused`, `invalid`: the FAULT_CTRL frames read), and
/// `ecu_messages`: per message of the ECU's own that the profile's `[ecu]` supervises, `name`,
/// `accepted`, `timeouts` and `rejected` (`[kind, count]` pairs, the kinds that occurred), and
/// `ecu_rejected`, their rejections per kind over all of them.
#[derive(Debug, Clone, Serialize)]
pub struct PlantSummary {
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
    /// Frames another node sent on the plant's output IDs, per output message (BusConflict).
    pub bus_conflicts: Vec<(String, u64)>,
    /// Times the bus was lost (interface gone, down, bus-off) and for how long (BusLost).
    pub outages: Outages,
    /// What became of the FAULT_CTRL frames read (refused without `--allow-fault-injection`).
    pub fault_ctrl: super::FaultCtrlCounts,
    /// The ECU's own messages the profile's `[ecu]` supervises, one entry each.
    pub ecu_messages: Vec<EcuMessageCount>,
    /// Frames of the ECU's own messages rejected per kind, all messages together.
    pub ecu_rejected: Vec<(&'static str, u64)>,
}

/// What the plant counted of one of the ECU's own messages (`[ecu]`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct EcuMessageCount {
    /// The message's name in the DBC.
    pub name: String,
    /// Frames accepted.
    pub accepted: u64,
    /// Times it went missing for its timeout.
    pub timeouts: u64,
    /// Frames rejected, by kind (only the kinds that occurred).
    pub rejected: Vec<(&'static str, u64)>,
}

impl EcuMessageCount {
    /// Per message of `profile.ecu()`, from the plant's counts of them.
    pub fn of(profile: &BusProfile, counts: &crate::bus::supervision::RxCounts) -> Vec<Self> {
        profile
            .ecu()
            .messages
            .iter()
            .enumerate()
            .map(|(k, w)| Self {
                name: w.map.name().to_owned(),
                accepted: counts.accepted(k),
                timeouts: counts.timeouts(k),
                rejected: RejectKind::ALL
                    .iter()
                    .map(|&kind| (reject_name(kind), counts.rejected_of(k, kind)))
                    .filter(|(_, n)| *n > 0)
                    .collect(),
            })
            .collect()
    }

    /// `NAME accepted N, timeouts N[, KIND N...]`.
    pub fn text(&self) -> String {
        let mut t = format!(
            "{} accepted {}, timeouts {}",
            self.name, self.accepted, self.timeouts
        );
        for (kind, n) in &self.rejected {
            t += &format!(", {kind} {n}");
        }
        t
    }
}

impl PlantSummary {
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
            bus_conflicts: Vec::new(),
            outages: Outages::default(),
            fault_ctrl: c.fault_ctrl,
            ecu_messages: EcuMessageCount::of(profile, &c.ecu),
            ecu_rejected: RejectKind::ALL
                .iter()
                .map(|&k| (reject_name(k), c.ecu.rejected(k)))
                .collect(),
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
             bus outages   {}\nfault control {} applied, {} refused (the plant takes them with --allow-fault-injection), {} invalid\nlog records dropped {}\n{}",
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
            if self.ecu_messages.is_empty() {
                String::new()
            } else {
                format!(
                    "ecu messages  {}\n",
                    self.ecu_messages
                        .iter()
                        .map(EcuMessageCount::text)
                        .collect::<Vec<_>>()
                        .join("; ")
                )
            },
        )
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

/// What the logging thread does with the loop's records: handed to the plant by its caller (the
/// `rollplant run` command's CSV, candump log and viewers; a campaign's record of the case).
pub struct Recorder {
    /// Called on the logging thread with each record, in the loop's order.
    pub record: Box<dyn FnMut(LogRecord) + Send>,
    /// Set by the recorder when a log could not be written: the plant raises LogWriteError in
    /// every tick from then on.
    pub failed: Arc<AtomicBool>,
}

impl Recorder {
    /// A recorder that keeps nothing.
    pub fn none() -> Self {
        Self {
            record: Box::new(|_| {}),
            failed: Arc::new(AtomicBool::new(false)),
        }
    }
}

/// How the plant runs in real time.
#[derive(Debug, Clone, Copy)]
pub struct RealTimeSettings {
    /// The loop thread's real-time set-up.
    pub rt: RtOptions,
    /// The loop's clock (with its spin margin).
    pub clock: MonotonicClock,
    /// Stop after this many releases (`None`: run until the stop flag).
    pub releases: Option<u64>,
    /// Puts the loop's releases on a phase grid of CLOCK_MONOTONIC (see
    /// [`LoopConfig::phase_anchor_ns`]).
    pub phase_anchor_ns: Option<u64>,
    /// Stop at the tick a PLANT_CTRL Pause stops the running plant, as well as on the stop flag:
    /// a campaign's in-process plant, whose case ends there. Its supervision then counts no
    /// command timeout for the time the driver takes to wind down after its last command (a
    /// STEER_CMD timeout the bench itself caused, after the case, on a loaded machine).
    pub stop_at_pause: bool,
}

/// Runs `plant` on `bus` (opened on [`super::plant_filter`], best with reconnection) in real
/// time until `stop` is set or the releases have passed, handing
/// every record to `recorder` on the logging thread (joined before this returns). `on_setup`
/// gets the loop's real-time set-up report before the first tick.
pub fn run(
    plant: Plant,
    bus: Box<dyn Transport>,
    settings: RealTimeSettings,
    recorder: Recorder,
    stop: Arc<AtomicBool>,
    on_setup: impl FnOnce(&str),
) -> anyhow::Result<PlantSummary> {
    let profile = Arc::clone(plant.profile());
    let period_ns = period_ns(&plant);
    let Recorder { record, failed } = recorder;
    let (sink, log_thread) = rt::spawn_logger(LOG_CAPACITY, Duration::from_millis(2), record)?;
    let config = LoopConfig {
        period_ns,
        releases: settings.releases,
        overrun: super::overrun_policy(plant.settings().overrun, period_ns),
        phase_anchor_ns: settings.phase_anchor_ns,
        ..LoopConfig::default()
    };
    let mut handler = PlantOnBus::new(plant, bus);
    handler.log_failed = failed;
    handler.stop_at_pause = settings.stop_at_pause;
    let (setup, join) = rt::spawn_loop(settings.rt, settings.clock, config, handler, sink, stop)?;
    on_setup(&setup.to_string());
    let outcome = join
        .join()
        .map_err(|_| anyhow::anyhow!("the loop thread panicked"))??;
    log_thread.join()?;
    let h = &outcome.handler;
    let mut summary = PlantSummary::new(
        &profile,
        &outcome.stats,
        &h.plant.counters(),
        h.bus.counters(),
        h.errors,
        outcome.log_dropped,
    );
    summary.bus_conflicts = h.conflicts();
    summary.outages = h.bus.outages();
    Ok(summary)
}

/// The plant's thread: [`run`] until its stop flag.
pub type PlantThread = std::thread::JoinHandle<anyhow::Result<PlantSummary>>;

/// Starts [`run`] on a thread of its own; returns once its loop runs, with its set-up report.
/// If it fails to start, its error says why.
pub fn spawn(
    plant: Plant,
    bus: Box<dyn Transport>,
    settings: RealTimeSettings,
    recorder: Recorder,
    stop: Arc<AtomicBool>,
) -> anyhow::Result<(String, PlantThread)> {
    spawn_with_setup(move |on_setup| run(plant, bus, settings, recorder, stop, on_setup))
}

/// The plant's loop period, ns: its step.
pub fn period_ns(plant: &Plant) -> u64 {
    (plant.settings().dt * 1e9).round() as u64
}

/// Runs `run` on a thread named `bench-plant`, handing it a set-up callback; returns once the
/// callback was called, with its report, or with the thread's error if it ended first.
pub fn spawn_with_setup<T: Send + 'static>(
    run: impl FnOnce(&mut dyn FnMut(&str)) -> anyhow::Result<T> + Send + 'static,
) -> anyhow::Result<(String, std::thread::JoinHandle<anyhow::Result<T>>)> {
    let (setup_tx, setup_rx) = crossbeam_channel::bounded::<String>(1);
    let plant = std::thread::Builder::new()
        .name("bench-plant".into())
        .spawn(move || {
            run(&mut |s: &str| {
                let _ = setup_tx.send(s.to_owned());
            })
        })
        .context("cannot start the plant thread")?;
    // The plant's loop is running once its set-up report arrives; if the thread ends first, it
    // failed to start and its error says why.
    match setup_rx.recv() {
        Ok(setup) => Ok((setup, plant)),
        Err(_) => {
            let e = plant
                .join()
                .map_err(|_| anyhow::anyhow!("the plant thread panicked"))?
                .err()
                .unwrap_or_else(|| anyhow::anyhow!("the plant ended before it started"));
            Err(e.context("the plant did not start"))
        }
    }
}
