//! Watching a run: the plant's samples and frames recorded to an MCAP file (`--mcap`), served
//! live to Foxglove over its WebSocket protocol (`--foxglove`) and streamed to PlotJuggler over
//! UDP (`--plotjuggler`).
//!
//! The loop never sees any of this. The logging thread hands each record to [`Live::consume`],
//! which decimates the ticks to the sample rate (`--foxglove-rate`) and passes samples and
//! frames to one thread per recorder over bounded channels with `try_send`: a recorder that falls
//! behind loses records, counted in [`LiveSummary`], and never delays the logging thread.

pub mod foxglove_ws;
pub mod mcap_file;
pub mod messages;
pub mod plotjuggler;
pub mod scene;

use crate::bus::{BusProfile, FaultBits};
use crate::can::Frame;
use crate::model::{Inputs, Outputs, VehicleParams};
use anyhow::{Context, bail};
use crossbeam_channel::{Sender, TrySendError};
use serde::Serialize;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;

/// Where `--foxglove` without an address listens.
pub const DEFAULT_FOXGLOVE: &str = "127.0.0.1:8765";

/// Records each recorder's channel holds.
const CHANNEL_CAPACITY: usize = 16_384;

/// What to record or stream (the command line's `--mcap`, `--foxglove`, `--foxglove-rate`,
/// `--plotjuggler`).
#[derive(Debug, Clone, PartialEq)]
pub struct LiveOptions {
    /// Record the run as an MCAP file here.
    pub mcap: Option<PathBuf>,
    /// Serve the topics over the Foxglove WebSocket protocol on this HOST:PORT.
    pub foxglove: Option<String>,
    /// Sample rate of the recording and the streams, Hz; it must divide the loop rate.
    pub rate_hz: f64,
    /// Send one JSON object per sample over UDP to PlotJuggler at this HOST:PORT.
    pub plotjuggler: Option<String>,
}

impl Default for LiveOptions {
    fn default() -> Self {
        Self {
            mcap: None,
            foxglove: None,
            rate_hz: 100.0,
            plotjuggler: None,
        }
    }
}

impl LiveOptions {
    /// Whether anything is to be recorded or streamed.
    pub fn any(&self) -> bool {
        self.mcap.is_some() || self.foxglove.is_some() || self.plotjuggler.is_some()
    }
}

/// The number of model steps of `dt` seconds per sample at `rate_hz`; refused unless the rate is
/// positive, at most the loop rate and divides it.
pub fn decimation(rate_hz: f64, dt: f64) -> anyhow::Result<u64> {
    let loop_hz = 1.0 / dt;
    if !(rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= loop_hz * (1.0 + 1e-9)) {
        bail!(
            "--foxglove-rate {rate_hz} Hz must be positive and at most the loop rate {loop_hz} Hz"
        );
    }
    let n = (loop_hz / rate_hz).round();
    if ((loop_hz / rate_hz) - n).abs() > 1e-6 * n {
        // The rates either side that do: one sample every n steps, or every n + 1.
        let (lo, hi) = (
            (loop_hz / rate_hz).ceil(),
            (loop_hz / rate_hz).floor().max(1.0),
        );
        let hz = |steps: f64| {
            let t = format!("{:.3}", loop_hz / steps);
            let t = t.trim_end_matches('0').trim_end_matches('.');
            match steps as u64 {
                1 => format!("{t} Hz (every step)"),
                n => format!("{t} Hz (every {n} steps)"),
            }
        };
        bail!(
            "--foxglove-rate {rate_hz} Hz does not divide the loop rate {loop_hz} Hz: try {} or {}",
            hz(hi),
            hz(lo)
        );
    }
    Ok(n as u64)
}

/// One tick of the plant, as the recorders see it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiveSample {
    /// Loop tick index (in `simulate`, the step index).
    pub tick: u64,
    /// Loop time of the tick, ns (in `simulate`, model time).
    pub now_ns: u64,
    /// Model time, s.
    pub time_s: f64,
    /// The model's outputs.
    pub out: Outputs,
    /// The inputs it stepped with.
    pub inputs: Inputs,
    /// The last accepted road-wheel angle command, rad.
    pub steer_command: f64,
    /// Run state code (0 idle, 1 running, 2 paused, 3 faulted).
    pub mode: u8,
    /// The steering command timed out.
    pub steer_timed_out: bool,
    /// Faults seen so far.
    pub faults: FaultBits,
    /// Frames rejected so far, by kind, in the order of `RejectKind::ALL`.
    pub rejected: [u64; 7],
    /// The tick woke more than a period late.
    pub overrun: bool,
    /// Wake-up lateness of the tick, ns.
    pub lateness_ns: u64,
}

/// What the logging thread hands over.
// Records are copied into preallocated channel slots; boxing the tick would allocate.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LiveRecord {
    /// A tick.
    Tick(LiveSample),
    /// A frame the plant read, with the loop's time, ns.
    FrameIn(u64, Frame),
    /// A frame the plant sent, with the loop's time, ns.
    FrameOut(u64, Frame),
}

/// Loop timing accumulated up to a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SampleTiming {
    /// Overrun ticks so far.
    pub overruns: u64,
    /// Worst lateness since the previous sample, ns.
    pub worst_lateness_ns: u64,
}

/// What a recorder thread is given.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy)]
pub enum Item {
    /// A sample with the timing accumulated up to it; `log_time_ns` on the recording's clock.
    Sample {
        /// Time of the sample on the recording's clock, ns.
        log_time_ns: u64,
        /// The sample.
        sample: LiveSample,
        /// The timing up to it.
        status: SampleTiming,
    },
    /// A frame.
    Frame {
        /// Time of the frame on the recording's clock, ns.
        log_time_ns: u64,
        /// Read by the plant (true) or sent (false).
        received: bool,
        /// The frame.
        frame: Frame,
    },
}

/// What one recorder did.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct RecorderCounts {
    /// Messages (or datagrams) written.
    pub written: u64,
    /// Records dropped because the recorder fell behind.
    pub dropped: u64,
    /// Writes that failed (UDP sends refused; viewers whose connection failed or was refused;
    /// the first MCAP write error closes the recording).
    pub errors: u64,
    /// Why the recording stopped being written, if it did (it is incomplete).
    pub failed: Option<String>,
    /// Viewers that connected (the Foxglove server; 0 for the others).
    pub clients: u64,
}

/// What the recorders did, for the run's summary.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct LiveSummary {
    /// Sample rate, Hz (0 when nothing was recorded or streamed).
    pub rate_hz: f64,
    /// The MCAP recording.
    pub mcap: Option<RecorderCounts>,
    /// The Foxglove server (messages written to viewers, summed over them).
    pub foxglove: Option<RecorderCounts>,
    /// The PlotJuggler stream.
    pub plotjuggler: Option<RecorderCounts>,
}

impl LiveSummary {
    /// One line per recorder, empty when there is none.
    pub fn text(&self) -> String {
        let mut s = String::new();
        for (name, c) in [
            ("mcap", &self.mcap),
            ("foxglove", &self.foxglove),
            ("plotjuggler", &self.plotjuggler),
        ] {
            if let Some(c) = c {
                s.push_str(&format!(
                    "{name:<13} {} messages at {} Hz, {} dropped, {} errors",
                    c.written, self.rate_hz, c.dropped, c.errors
                ));
                if name == "foxglove" {
                    let plural = if c.clients == 1 { "" } else { "s" };
                    s.push_str(&format!(", {} viewer{plural}", c.clients));
                }
                s.push('\n');
            }
        }
        s
    }

    /// The recordings that could not be written, one line each.
    pub fn failures(&self) -> Vec<String> {
        [
            ("MCAP recording", &self.mcap),
            ("PlotJuggler stream", &self.plotjuggler),
        ]
        .into_iter()
        .filter_map(|(name, c)| Some(format!("{name}: {}", c.as_ref()?.failed.as_ref()?)))
        .collect()
    }
}

/// A recorder: consumes items on its own thread.
pub trait Sink: Send + 'static {
    /// Records one item.
    fn record(&mut self, item: &Item) -> Result<(), String>;
    /// Ends the recording (flushes, writes the summary).
    fn finish(&mut self) -> Result<(), String>;
    /// What it wrote and what failed.
    fn counts(&self) -> RecorderCounts;
}

struct Worker {
    tx: Sender<Item>,
    dropped: u64,
    frames: bool,
    handle: JoinHandle<RecorderCounts>,
}

impl Worker {
    /// Starts recorder `sink` on its own thread; a write that fails is warned about at once
    /// and sets `failed_flag` (the loop raises LogWriteError), and the recording is then left
    /// alone (incomplete) while the run goes on.
    fn spawn(
        name: &str,
        what: String,
        frames: bool,
        mut sink: Box<dyn Sink>,
        failed_flag: Arc<AtomicBool>,
    ) -> anyhow::Result<Self> {
        let (tx, rx) = crossbeam_channel::bounded::<Item>(CHANNEL_CAPACITY);
        let handle = std::thread::Builder::new()
            .name(name.into())
            .spawn(move || {
                let mut failed = None;
                let fail = |e: String| {
                    eprintln!(
                        "warning: writing the {what} failed: {e}; the run goes on without it (it is incomplete)"
                    );
                    failed_flag.store(true, Ordering::Relaxed);
                    Some(e)
                };
                // Keep draining after a failure, so the sender never waits on a dead recorder.
                for item in rx.iter() {
                    if failed.is_none()
                        && let Err(e) = sink.record(&item)
                    {
                        failed = fail(e);
                    }
                }
                if failed.is_none()
                    && let Err(e) = sink.finish()
                {
                    failed = fail(e);
                }
                RecorderCounts {
                    failed,
                    ..sink.counts()
                }
            })
            .with_context(|| format!("cannot start the {name} thread"))?;
        Ok(Self {
            tx,
            dropped: 0,
            frames,
            handle,
        })
    }

    fn send(&mut self, item: Item) {
        match self.tx.try_send(item) {
            Ok(()) => {}
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => self.dropped += 1,
        }
    }

    fn finish(self, what: &str) -> anyhow::Result<RecorderCounts> {
        drop(self.tx);
        let mut counts = self
            .handle
            .join()
            .map_err(|_| anyhow::anyhow!("the {what} thread panicked"))?;
        counts.dropped += self.dropped;
        Ok(counts)
    }
}

/// The recorders of a run, fed from the logging thread.
pub struct Live {
    decimation: u64,
    rate_hz: f64,
    /// Added to loop times to give the recording's clock (wall-clock time in a real-time run).
    clock_offset_ns: i128,
    status: SampleTiming,
    mcap: Option<Worker>,
    foxglove: Option<Worker>,
    foxglove_addr: Option<std::net::SocketAddr>,
    plotjuggler: Option<Worker>,
}

impl Live {
    /// Starts the recorders `args` asks for (None when it asks for none), for a loop of period
    /// `dt` s speaking `profile`, of a vehicle of `params` (the 3D scene's geometry);
    /// `clock_offset_ns` is added to loop times. Files and sockets are opened here, so a bad
    /// path or address fails before the run starts. A recording that cannot be written later
    /// sets `failed` (see [`LiveSummary::failures`]).
    pub fn start(
        args: &LiveOptions,
        profile: &Arc<BusProfile>,
        params: &VehicleParams,
        dt: f64,
        clock_offset_ns: i128,
        failed: Arc<AtomicBool>,
    ) -> anyhow::Result<Option<Self>> {
        if !args.any() {
            return Ok(None);
        }
        let decimation = decimation(args.rate_hz, dt)?;
        let geometry = scene::Geometry::of(params);
        let mcap = match &args.mcap {
            Some(path) => Some(Worker::spawn(
                "rec-mcap",
                format!("MCAP recording {}", path.display()),
                true,
                Box::new(mcap_file::McapRecorder::create(path, profile, geometry)?),
                Arc::clone(&failed),
            )?),
            None => None,
        };
        let (foxglove, foxglove_addr) = match &args.foxglove {
            Some(addr) => {
                let server = foxglove_ws::FoxgloveServer::bind(addr, profile, geometry)?;
                let at = server.local_addr();
                (
                    // A live view is not a log: a failing viewer raises no LogWriteError.
                    Some(Worker::spawn(
                        "rec-foxglove",
                        format!("Foxglove server on {at}"),
                        true,
                        Box::new(server),
                        Arc::new(AtomicBool::new(false)),
                    )?),
                    Some(at),
                )
            }
            None => (None, None),
        };
        let plotjuggler = match &args.plotjuggler {
            Some(addr) => Some(Worker::spawn(
                "rec-plotjuggler",
                format!("PlotJuggler stream to {addr}"),
                false,
                Box::new(plotjuggler::PlotJuggler::connect(addr)?),
                failed,
            )?),
            None => None,
        };
        Ok(Some(Self {
            decimation,
            rate_hz: args.rate_hz,
            clock_offset_ns,
            status: SampleTiming::default(),
            mcap,
            foxglove,
            foxglove_addr,
            plotjuggler,
        }))
    }

    /// What is being recorded or served where, one line each (for the set-up report).
    pub fn describe(&self) -> String {
        let mut s = String::new();
        if let Some(a) = self.foxglove_addr {
            s.push_str(&format!(
                "foxglove: serving ws://{a} (Foxglove: Open connection, Foxglove WebSocket)\n"
            ));
        }
        s
    }

    fn clock(&self, ns: u64) -> u64 {
        (i128::from(ns) + self.clock_offset_ns).clamp(0, i128::from(u64::MAX)) as u64
    }

    /// Takes one record: every tick counts towards the status, every `decimation`-th is a
    /// sample; frames go to the recorders that take frames.
    pub fn consume(&mut self, record: LiveRecord) {
        let item = match record {
            LiveRecord::Tick(sample) => {
                self.status.overruns += u64::from(sample.overrun);
                self.status.worst_lateness_ns =
                    self.status.worst_lateness_ns.max(sample.lateness_ns);
                if !sample.tick.is_multiple_of(self.decimation) {
                    return;
                }
                let item = Item::Sample {
                    log_time_ns: self.clock(sample.now_ns),
                    sample,
                    status: self.status,
                };
                self.status.worst_lateness_ns = 0;
                item
            }
            LiveRecord::FrameIn(ns, frame) | LiveRecord::FrameOut(ns, frame) => Item::Frame {
                log_time_ns: self.clock(ns),
                received: matches!(record, LiveRecord::FrameIn(..)),
                frame,
            },
        };
        let is_frame = matches!(item, Item::Frame { .. });
        for w in [&mut self.mcap, &mut self.foxglove, &mut self.plotjuggler]
            .into_iter()
            .flatten()
        {
            if !is_frame || w.frames {
                w.send(item);
            }
        }
    }

    /// Closes the channels, waits for the recorders to finish and returns their counts (with
    /// what failed, if anything did).
    pub fn finish(self) -> anyhow::Result<LiveSummary> {
        Ok(LiveSummary {
            rate_hz: self.rate_hz,
            mcap: self
                .mcap
                .map(|w| w.finish("the MCAP recording"))
                .transpose()?,
            foxglove: self
                .foxglove
                .map(|w| w.finish("the Foxglove server"))
                .transpose()?,
            plotjuggler: self
                .plotjuggler
                .map(|w| w.finish("the PlotJuggler stream"))
                .transpose()?,
        })
    }
}

/// Writes an offline run (`simulate`) as MCAP: `samples` one per step of `dt` (decimated to
/// `rate_hz`), with the inputs `inputs` (the rule's steering is in each sample's outputs) and
/// `frames` the plant would have published, at model time, for a vehicle of `params`.
pub fn write_offline_mcap(
    path: &std::path::Path,
    profile: &Arc<BusProfile>,
    (rate_hz, dt): (f64, f64),
    params: &VehicleParams,
    samples: &[crate::sim::Sample],
    inputs: Inputs,
    frames: &[(u64, Frame)],
) -> anyhow::Result<RecorderCounts> {
    let n = decimation(rate_hz, dt)?;
    let rollover_roll = params.body.rollover_roll_rad;
    let mut rec = mcap_file::McapRecorder::create(path, profile, scene::Geometry::of(params))?;
    let mut frames = frames.iter().peekable();
    // The recorder's errors name the file.
    let fail = |e: String| anyhow::anyhow!("cannot write the MCAP recording {e}");
    for (tick, s) in samples.iter().enumerate() {
        let now_ns = (s.time * 1e9).round() as u64;
        // The frames published at a step come after its sample, as in a real-time run's log.
        let sample = LiveSample {
            tick: tick as u64,
            now_ns,
            time_s: s.time,
            out: s.out,
            inputs: Inputs {
                road_wheel_angle: s.out.road_wheel_angle,
                ..inputs
            },
            steer_command: s.out.road_wheel_angle,
            mode: 1,
            steer_timed_out: false,
            faults: offline_faults(&s.out, rollover_roll),
            rejected: [0; 7],
            overrun: false,
            lateness_ns: 0,
        };
        if (tick as u64).is_multiple_of(n) {
            rec.record(&Item::Sample {
                log_time_ns: now_ns,
                sample,
                status: SampleTiming::default(),
            })
            .map_err(fail)?;
        }
        while let Some((t, f)) = frames.next_if(|(t, _)| *t <= now_ns) {
            rec.record(&Item::Frame {
                log_time_ns: *t,
                received: false,
                frame: *f,
            })
            .map_err(fail)?;
        }
    }
    for (t, f) in frames {
        rec.record(&Item::Frame {
            log_time_ns: *t,
            received: false,
            frame: *f,
        })
        .map_err(fail)?;
    }
    rec.finish().map_err(fail)?;
    Ok(rec.counts())
}

/// The faults an offline run raises: lift-off and rollover.
fn offline_faults(o: &Outputs, rollover_roll: f64) -> FaultBits {
    let mut f = FaultBits::NONE;
    if o.wheel_lifted().iter().any(|&l| l) {
        f |= FaultBits::WHEEL_LIFT_OFF;
    }
    if o.rolled_over(rollover_roll) {
        f |= FaultBits::ROLLOVER;
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A recorder stuck in its first write until `release` closes.
    struct Stuck {
        release: crossbeam_channel::Receiver<()>,
        written: u64,
    }

    impl Sink for Stuck {
        fn record(&mut self, _: &Item) -> Result<(), String> {
            let _ = self.release.recv();
            self.written += 1;
            Ok(())
        }
        fn finish(&mut self) -> Result<(), String> {
            Ok(())
        }
        fn counts(&self) -> RecorderCounts {
            RecorderCounts {
                written: self.written,
                ..RecorderCounts::default()
            }
        }
    }

    fn sample(tick: u64) -> LiveRecord {
        LiveRecord::Tick(LiveSample {
            tick,
            now_ns: tick * 1_000_000,
            time_s: tick as f64 * 1e-3,
            out: Outputs::default(),
            inputs: Inputs::new(crate::model::BarMode::Passive, 20.0),
            steer_command: 0.0,
            mode: 1,
            steer_timed_out: false,
            faults: FaultBits::NONE,
            rejected: [0; 7],
            overrun: tick.is_multiple_of(7),
            lateness_ns: tick,
        })
    }

    #[test]
    fn a_stuck_recorder_drops_and_counts_and_never_blocks_the_feed() {
        let (release_tx, release) = crossbeam_channel::bounded::<()>(0);
        let stuck = Stuck {
            release,
            written: 0,
        };
        let mut live = Live {
            decimation: 1,
            rate_hz: 1000.0,
            clock_offset_ns: 0,
            status: SampleTiming::default(),
            mcap: Some(
                Worker::spawn(
                    "stuck",
                    "stuck recorder".into(),
                    true,
                    Box::new(stuck),
                    Arc::new(AtomicBool::new(false)),
                )
                .unwrap(),
            ),
            foxglove: None,
            foxglove_addr: None,
            plotjuggler: None,
        };
        let n = CHANNEL_CAPACITY as u64 + 1000;
        // With the recorder stuck, every record beyond the channel (and the one it holds) is
        // dropped; were consume to wait, this loop would never end.
        for tick in 0..n {
            live.consume(sample(tick));
        }
        let dropped = live.mcap.as_ref().unwrap().dropped;
        assert!(
            dropped == n - CHANNEL_CAPACITY as u64 || dropped == n - CHANNEL_CAPACITY as u64 - 1,
            "{dropped} dropped of {n}"
        );
        assert_eq!(live.status.overruns, n.div_ceil(7));
        drop(release_tx);
        let summary = live.finish().unwrap();
        let c = summary.mcap.unwrap();
        assert_eq!(c.written + c.dropped, n);
        assert_eq!(c.dropped, dropped);
    }
}
