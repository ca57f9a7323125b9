//! The logs the commands write as a run goes: the candump log (one writer for every command: the
//! plant's frames, the ECU's `--record`, `simulate --candump`, the campaign report's bus logs)
//! and the plant's recorder, handed to the plant as its [`plant::Recorder`]: CSV of the state,
//! candump of the frames, the viewers (`live`), and the warnings the logging thread prints.

use crate::bus::BusProfile;
use crate::can::candump::{CandumpLine, CandumpWriter, Direction};
use crate::can::{CanId, Frame};
use crate::live::{Live, LiveOptions, LiveRecord, LiveSample, LiveSummary};
use crate::plant::{self, FaultCtrlRejected, LogRecord, Plant};
use crate::report::{csv_header, write_csv_row};
use crate::sim::Sample;
use anyhow::Context;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

/// A candump log file being written.
pub struct CandumpFile {
    path: PathBuf,
    out: CandumpWriter<BufWriter<File>>,
    interface: String,
    /// Added to each record's time, ns: CLOCK_REALTIME minus CLOCK_MONOTONIC for wall-clock
    /// times, 0 to keep the loop's.
    offset_ns: i128,
}

impl CandumpFile {
    /// Creates the log at `path`; its lines name `interface`, their times shifted by `offset_ns`
    /// taken down to a whole microsecond (the log's resolution), so that the difference of two
    /// logged times is the difference of the loop's (whole-microsecond) times.
    pub fn create(path: &Path, interface: &str, offset_ns: i128) -> anyhow::Result<Self> {
        Ok(Self {
            path: path.to_owned(),
            out: CandumpWriter::new(BufWriter::new(create(path)?)),
            interface: interface.to_owned(),
            offset_ns: offset_ns - offset_ns.rem_euclid(1_000),
        })
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes one frame at `ns` (the loop's time), with its direction if it has one.
    pub fn write(
        &mut self,
        ns: u64,
        frame: Frame,
        direction: Option<Direction>,
    ) -> std::io::Result<()> {
        self.out.write_record(&CandumpLine {
            timestamp_ns: (i128::from(ns) + self.offset_ns).max(0) as u64,
            interface: self.interface.clone(),
            frame,
            direction,
        })
    }

    /// Flushes and closes the log.
    pub fn finish(self) -> std::io::Result<()> {
        self.out.into_inner().and_then(|mut b| b.flush())
    }
}

/// Creates `path`, its error naming it.
fn create(path: &Path) -> anyhow::Result<File> {
    File::create(path).with_context(|| format!("cannot create {}", path.display()))
}

/// What the plant's recorder writes: files by path and the viewers.
#[derive(Debug, Clone, Default)]
pub struct RecorderSettings {
    /// The state of every tick as CSV.
    pub csv: Option<PathBuf>,
    /// Every frame in (R) and out (T) as a candump log.
    pub candump: Option<PathBuf>,
    /// Recording and streaming (MCAP, Foxglove, PlotJuggler).
    pub live: LiveOptions,
}

/// Invalid FAULT_CTRL frames the logging thread warns about, one line each.
const FAULT_CTRL_WARNINGS: u32 = 10;

/// Writes what the plant's loop logs: CSV of the state, candump of the frames, the viewers.
/// Runs on the logging thread.
///
/// A log that cannot be written is warned about at once (stderr), closed and left alone for the
/// rest of the run, and the plant is told (LogWriteError); the other logs go on.
pub struct PlantRecorder {
    csv: Option<(PathBuf, BufWriter<File>)>,
    candump: Option<CandumpFile>,
    /// What failed, one line per log.
    failed: Vec<String>,
    log_failed: Arc<AtomicBool>,
    live: Option<Live>,
    profile: Arc<BusProfile>,
    /// Output IDs another node was warned about (each once).
    conflicts_warned: Vec<CanId>,
    fault_ctrl_refusal_warned: bool,
    fault_ctrl_invalid_warned: u32,
}

/// What the plant's recorder did, once the run has stopped.
pub struct Recorded {
    /// What the recorders and streams wrote and dropped.
    pub live: LiveSummary,
    /// Logs that could not be written, one line each.
    pub log_errors: Vec<String>,
}

impl PlantRecorder {
    /// Starts the viewers and creates the files `logs` asks for, for `plant` on `interface`
    /// (the candump lines' name).
    pub fn start(logs: &RecorderSettings, plant: &Plant, interface: &str) -> anyhow::Result<Self> {
        // Measured as the transports measure theirs: the closest of three bracketed reads, so a
        // preemption between the two clocks' reads cannot shift every logged time by its length.
        let realtime_offset_ns = crate::can::transport::ArrivalClock::new().offset_ns();
        let log_failed = Arc::new(AtomicBool::new(false));
        let profile = Arc::clone(plant.profile());
        let live = Live::start(
            &logs.live,
            &profile,
            plant.vehicle().params(),
            plant.settings().dt,
            realtime_offset_ns,
            Arc::clone(&log_failed),
        )?;
        let mut recorder = Self {
            csv: match &logs.csv {
                Some(path) => Some((path.clone(), BufWriter::new(create(path)?))),
                None => None,
            },
            candump: logs
                .candump
                .as_deref()
                .map(|path| CandumpFile::create(path, interface, realtime_offset_ns))
                .transpose()?,
            failed: Vec::new(),
            log_failed,
            live,
            profile,
            conflicts_warned: Vec::new(),
            fault_ctrl_refusal_warned: false,
            fault_ctrl_invalid_warned: 0,
        };
        if let Some((_, w)) = &mut recorder.csv
            && let Err(e) = writeln!(w, "{}", csv_header())
        {
            let (path, _) = recorder.csv.take().expect("csv log");
            recorder.fail("CSV", &path, &e);
        }
        Ok(recorder)
    }

    /// The viewers' set-up, for the set-up report (empty without one).
    pub fn describe(&self) -> String {
        self.live.as_ref().map(|l| l.describe()).unwrap_or_default()
    }

    /// The recorder as the plant takes it, writing through `this`.
    pub fn hook(this: &Arc<Mutex<Self>>) -> plant::Recorder {
        let failed = Arc::clone(&this.lock().expect("recorder lock").log_failed);
        let this = Arc::clone(this);
        plant::Recorder {
            record: Box::new(move |r| this.lock().expect("recorder lock").consume(r)),
            failed,
        }
    }

    /// A log failed: warn now, note it, tell the loop.
    fn fail(&mut self, what: &str, path: &Path, e: &std::io::Error) {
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
    fn warn_fault_ctrl(&mut self, why: FaultCtrlRejected) {
        match why {
            FaultCtrlRejected::NotAllowed if !self.fault_ctrl_refusal_warned => {
                self.fault_ctrl_refusal_warned = true;
                eprintln!(
                    "warning: FAULT_CTRL refused (and counted): this plant takes faults over the \
                     bus only when started with --allow-fault-injection"
                );
            }
            FaultCtrlRejected::NotAllowed => {}
            FaultCtrlRejected::Invalid(e) => {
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
                if let Some((_, w)) = &mut self.csv {
                    let sample = Sample {
                        time: t.model_time_s,
                        out: t.out,
                    };
                    if let Err(e) = write_csv_row(w, &sample) {
                        let (path, _) = self.csv.take().expect("csv log");
                        self.fail("CSV", &path, &e);
                    }
                }
            }
            LogRecord::FrameIn(ns, frame)
            | LogRecord::Conflict(ns, frame)
            | LogRecord::FrameOut(ns, frame) => {
                if let Some(w) = &mut self.candump {
                    let direction = if matches!(record, LogRecord::FrameOut(..)) {
                        Direction::Transmitted
                    } else {
                        Direction::Received
                    };
                    if let Err(e) = w.write(ns, frame, Some(direction)) {
                        let w = self.candump.take().expect("candump log");
                        self.fail("candump", w.path(), &e);
                    }
                }
            }
            LogRecord::FaultCtrlRejected(..) => {}
        }
    }

    /// Flushes the logs that are still open (a flush that fails counts as a failed log) and
    /// stops the viewers.
    pub fn finish(&mut self) -> anyhow::Result<Recorded> {
        if let Some((path, mut w)) = self.csv.take()
            && let Err(e) = w.flush()
        {
            self.fail("CSV", &path, &e);
        }
        if let Some(w) = self.candump.take() {
            let path = w.path().to_owned();
            if let Err(e) = w.finish() {
                self.fail("candump", &path, &e);
            }
        }
        let live = self.live.take().map(|l| l.finish()).transpose()?;
        let live = live.unwrap_or_default();
        let mut log_errors = std::mem::take(&mut self.failed);
        log_errors.extend(live.failures());
        Ok(Recorded { live, log_errors })
    }
}

fn live_record(record: &LogRecord) -> Option<LiveRecord> {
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
