//! The plant on a bus, as the real-time loop's tick handler.
//!
//! Each tick reads what arrived, judges every frame at its arrival time, steps the plant and
//! sends what is due. Times are on the loop's clock: with [`PlantOnBus::new`] the transport's
//! arrival times ([`Received::arrival_ns`], `CLOCK_MONOTONIC`, the clock of
//! `rt::MonotonicClock`); with [`PlantOnBus::timed_at_read`] (a loop on another clock, such as
//! lockstep's manual one) the time of the tick that reads the frame.
//!
//! The step's time: a tick with more releases right behind it (a late tick with a backlog, or a
//! catch-up tick that is not the last) reads only what had arrived by its own release time
//! (`TickInfo::deadline_ns`); the first frame that arrived later waits in a one-frame slot for
//! the step whose release time it precedes. Any other tick reads everything that has arrived by
//! its wake-up. Within a step frames apply in arrival order, so the newest valid command wins;
//! the timeouts are checked at the step's time, counting from the step that applied the last
//! valid frame, so a catch-up after a stall is not a timeout. The log records each frame with
//! the time of the step that read it, so a lockstep replay sees the same steps and timeouts
//! (the plant's times are whole microseconds, the log's resolution);
//! the rate and counter verdicts, made at arrival times the log does not keep, replay the same
//! unless one hinged on less than a step (a sender pause within a step of 15 periods).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use super::core::{Plant, TickRecord, TickTiming};
use super::mode::PlantMode;
use crate::bus::FaultBits;
use crate::can::Frame;
use crate::can::transport::{Event, IdFilter, Received, Transport};
use crate::rt::{Flow, LogSink, TickHandler, TickInfo};

/// Most frames (commands and error frames) read from the bus in one tick; the rest wait for
/// the next tick, so that a flood cannot stall the loop.
pub const MAX_FRAMES_PER_TICK: usize = 256;

/// Most junk inputs (malformed datagrams, IDs outside the filter, our own datagrams) skipped in
/// one tick, counted apart from [`MAX_FRAMES_PER_TICK`]: junk never uses up the frames' budget,
/// and up to this much of it in a tick does not hold back the commands queued behind it. At
/// about 1 to 2 us per skipped datagram this bounds the tick's junk work to about 1 ms.
pub const JUNK_PER_TICK: u32 = 1024;

/// What the loop hands to the logging thread.
// Records are copied into the channel's preallocated slots; boxing the tick would allocate on
// the loop thread.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LogRecord {
    /// The plant's state after a tick.
    Tick(TickRecord),
    /// A frame the plant read, with the loop's time, ns.
    FrameIn(u64, Frame),
    /// A frame the plant sent, with the loop's time, ns.
    FrameOut(u64, Frame),
    /// A frame with one of the plant's own output IDs that the plant did not send (another node
    /// publishes on it), with the loop's time, ns: the logging thread warns once per ID and logs
    /// it as read (R), so that a replay of the log raises BusConflict at the same tick.
    Conflict(u64, Frame),
    /// A FAULT_CTRL frame the plant did not take, and why: the logging thread warns.
    FaultCtrlRejected(u64, super::FaultCtrlRejected),
}

/// Transport errors seen by the loop (the transport's own counters have the details).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct BusErrors {
    /// `recv` returned an error.
    pub recv: u64,
    /// `send` returned an error (a full queue among them).
    pub send: u64,
}

/// Which clock the frames' times are on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Arrivals {
    /// The transport's arrival times (`CLOCK_MONOTONIC`: the real loop's clock).
    Transport,
    /// The time of the tick that reads them (for loops on another clock).
    ReadTime,
}

/// The plant and its bus: each tick reads what arrived, ticks the plant, sends what is due.
pub struct PlantOnBus {
    /// The plant.
    pub plant: Plant,
    /// The bus.
    pub bus: Box<dyn Transport>,
    /// Transport errors.
    pub errors: BusErrors,
    arrivals: Arrivals,
    /// A frame read that arrived after the step's time, with its arrival time: the next step's.
    pending: Option<(u64, Frame)>,
    /// Receive-queue drops seen in the transport's counters so far.
    drops_seen: u64,
    /// Inputs of IDs outside the plant's filter the transport counted so far.
    ignored_seen: u64,
    /// Set by the logging side when a log could not be written: raises LogWriteError in every
    /// tick from then on (that log stays incomplete).
    pub log_failed: Arc<AtomicBool>,
    /// The plant's own output IDs: one of them arriving is a bus conflict.
    outputs: IdFilter,
    /// Conflicting frames by output message (the profile's order).
    conflicts: Vec<u64>,
    /// End the loop at the tick a PLANT_CTRL Pause stops a running plant: a campaign's
    /// in-process plant, whose run ends there (see [`super::RealTimeSettings::stop_at_pause`]).
    pub stop_at_pause: bool,
}

impl PlantOnBus {
    /// The plant on `bus`, judging frames at the transport's arrival times (on
    /// `CLOCK_MONOTONIC`, as the real-time loop's `MonotonicClock`).
    pub fn new(plant: Plant, bus: Box<dyn Transport>) -> Self {
        let outputs = plant.profile().outputs();
        let ids: Vec<_> = outputs.iter().map(|m| m.id()).collect();
        Self {
            conflicts: vec![0; outputs.len()],
            outputs: IdFilter::only(&ids),
            plant,
            bus,
            errors: BusErrors::default(),
            arrivals: Arrivals::Transport,
            pending: None,
            drops_seen: 0,
            ignored_seen: 0,
            log_failed: Arc::new(AtomicBool::new(false)),
            stop_at_pause: false,
        }
    }

    /// Frames received with one of the plant's output IDs, by output message: each one a
    /// frame another node sent on the plant's identifiers (the transports never return the
    /// plant's own frames).
    pub fn conflicts(&self) -> Vec<(String, u64)> {
        let profile = self.plant.profile();
        profile
            .outputs()
            .iter()
            .zip(&self.conflicts)
            .map(|(m, &n)| (m.name().to_owned(), n))
            .collect()
    }

    /// A frame on one of the plant's output IDs: counted, raised and handed to the logging
    /// thread, never applied.
    fn conflict(&mut self, frame: &Frame, now_ns: u64, log: &mut LogSink<LogRecord>) {
        let id = frame.can_id();
        if let Some(k) = self
            .plant
            .profile()
            .outputs()
            .iter()
            .position(|m| m.id() == id)
        {
            self.conflicts[k] += 1;
        }
        self.plant.raise(FaultBits::BUS_CONFLICT);
        log.send(LogRecord::Conflict(now_ns, *frame));
    }

    /// The plant on `bus` on a loop whose clock is not `CLOCK_MONOTONIC` (lockstep's manual
    /// clock): frames are timed at the step that reads them, as the transport's times would
    /// mean nothing on that clock.
    pub fn timed_at_read(plant: Plant, bus: Box<dyn Transport>) -> Self {
        Self {
            arrivals: Arrivals::ReadTime,
            ..Self::new(plant, bus)
        }
    }

    /// The time up to which tick `tick` reads arrivals (see the module doc), ns on the loop's
    /// clock.
    pub fn step_time(tick: &TickInfo) -> u64 {
        whole_us(if tick.backlog > 0 || tick.catch_up {
            tick.deadline_ns.min(tick.wake_ns)
        } else {
            tick.wake_ns
        })
    }

    fn arrival_of(&self, r: &Received, step_ns: u64) -> u64 {
        match self.arrivals {
            Arrivals::Transport => whole_us(r.arrival_ns),
            Arrivals::ReadTime => step_ns,
        }
    }

    /// A frame that arrived by the step's time: a command is applied, one on the plant's own
    /// output IDs is a conflict, judged at the same step as a command that arrived with it (a
    /// catch-up step does not see it before it arrived). True for a command.
    fn take(
        &mut self,
        frame: &Frame,
        arrival_ns: u64,
        step_ns: u64,
        log: &mut LogSink<LogRecord>,
    ) -> bool {
        if self.outputs.contains(frame.can_id()) {
            self.conflict(frame, step_ns, log);
            return false;
        }
        self.note_drops();
        self.apply(frame, arrival_ns, step_ns, log);
        true
    }

    fn apply(
        &mut self,
        frame: &Frame,
        arrival_ns: u64,
        step_ns: u64,
        log: &mut LogSink<LogRecord>,
    ) {
        self.plant.receive_arrived(frame, arrival_ns, step_ns);
        // Logged at the step's time: a log's ticks are runs of one time (replay groups by it).
        log.send(LogRecord::FrameIn(step_ns, *frame));
        if let Some(why) = self.plant.take_fault_ctrl_rejected() {
            log.send(LogRecord::FaultCtrlRejected(step_ns, why));
        }
    }

    /// Frames lost on a full receive queue since the last look: counted as the plant's drops
    /// (RxOverflow, RxDrops), and the counters of the commands start over, so that the step
    /// the loss leaves in a counter is not blamed on the ECU as a CounterJump (the next frame
    /// of each protected message is held until its successor proves the counter alive).
    fn note_drops(&mut self) {
        let drops = self.bus.rx_drops();
        if drops > self.drops_seen {
            let new = drops - self.drops_seen;
            self.plant
                .note_rx_drops(u32::try_from(new).unwrap_or(u32::MAX));
            self.plant.resynchronise();
            self.drops_seen = drops;
        }
    }

    /// One tick of the loop: reads what arrived by the step's time ([`Self::step_time`]), steps
    /// the plant, sends what is due.
    pub fn step(&mut self, tick: &TickInfo, log: &mut LogSink<LogRecord>) -> TickRecord {
        let step_ns = Self::step_time(tick);
        let mut frames = 0;
        let mut junk = JUNK_PER_TICK;
        let mut more = true;
        if let Some((arrival, frame)) = self.pending {
            if arrival <= step_ns {
                self.pending = None;
                frames += usize::from(self.take(&frame, arrival, step_ns, log));
            } else {
                more = false;
            }
        }
        while more && frames < MAX_FRAMES_PER_TICK && junk > 0 {
            match self.bus.recv_within(&mut junk) {
                Ok(Some(received)) => match received.event {
                    Event::Frame(frame) => {
                        let arrival = self.arrival_of(&received, step_ns);
                        if arrival > step_ns {
                            self.pending = Some((arrival, frame));
                            break;
                        }
                        frames += usize::from(self.take(&frame, arrival, step_ns, log));
                    }
                    // Error frames count against the junk budget: a babbling controller cannot
                    // take the commands' share.
                    Event::Error(_) => {
                        self.plant.note_error_frames(1);
                        junk = junk.saturating_sub(1);
                    }
                },
                Ok(None) => break,
                Err(_) => {
                    self.errors.recv += 1;
                    break;
                }
            }
        }
        self.note_drops();
        // Frames of IDs the plant does not read are skipped by the transport (the kernel's
        // filter drops them before they are seen on socketcan); the ones it saw raise UnknownId.
        let ignored = self.bus.counters().ignored;
        if ignored > self.ignored_seen {
            self.plant.raise(FaultBits::UNKNOWN_ID);
            self.ignored_seen = ignored;
        }
        let timing = TickTiming::from(tick);
        if self.bus.lost() {
            self.plant.raise(FaultBits::BUS_LOST);
        }
        if self.log_failed.load(Ordering::Relaxed) {
            self.plant.raise(FaultBits::LOG_WRITE_ERROR);
        }
        let (bus, errors) = (&mut self.bus, &mut self.errors);
        let record = self.plant.tick(step_ns, timing, &mut |frame| {
            if bus.send(frame).is_err() {
                errors.send += 1;
            }
            log.send(LogRecord::FrameOut(step_ns, *frame));
        });
        log.send(LogRecord::Tick(record));
        record
    }
}

/// `ns` down to a whole microsecond: the plant's clock reads in the candump log's resolution,
/// so a timeout that a replay of the log judges at the logged times falls on the same step as
/// in the run (a gap of 50 ms and 400 ns is a timeout; its log says 50 ms, which is not).
fn whole_us(ns: u64) -> u64 {
    ns - ns % 1_000
}

impl From<&TickInfo> for TickTiming {
    fn from(tick: &TickInfo) -> Self {
        Self {
            overrun: tick.overrun(),
            lateness_ns: tick.lateness_ns,
            reanchored: tick.reanchored,
            catch_up: tick.catch_up,
        }
    }
}

impl TickHandler<LogRecord> for PlantOnBus {
    fn tick(&mut self, tick: &TickInfo, log: &mut LogSink<LogRecord>) -> Flow {
        let before = self.plant.mode();
        let record = self.step(tick, log);
        if self.stop_at_pause && before == PlantMode::Running && record.mode == PlantMode::Paused {
            return Flow::Stop;
        }
        Flow::Continue
    }
}
