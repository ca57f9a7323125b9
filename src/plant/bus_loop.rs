//! The plant on a bus, as the real-time loop's tick handler.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use super::core::{Plant, TickRecord, TickTiming};
use crate::bus::FaultBits;
use crate::can::Frame;
use crate::can::transport::{Event, IdFilter, Transport};
use crate::rt::{Flow, LogSink, TickHandler, TickInfo};

/// Most frames read from the bus in one tick; the rest wait for the next tick, so that a flood
/// cannot stall the loop.
pub const MAX_FRAMES_PER_TICK: usize = 256;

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
    /// publishes on it), with the loop's time, ns: the logging thread warns once per ID.
    Conflict(u64, Frame),
}

/// Transport errors seen by the loop (the transport's own counters have the details).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct BusErrors {
    /// `recv` returned an error.
    pub recv: u64,
    /// `send` returned an error (a full queue among them).
    pub send: u64,
}

/// The plant and its bus: each tick reads what arrived, ticks the plant, sends what is due.
pub struct PlantOnBus {
    /// The plant.
    pub plant: Plant,
    /// The bus.
    pub bus: Box<dyn Transport>,
    /// Transport errors.
    pub errors: BusErrors,
    /// Set by the logging side when a log could not be written: raises LogWriteError in every
    /// tick from then on (that log stays incomplete).
    pub log_failed: Arc<AtomicBool>,
    /// The plant's own output IDs: one of them arriving is a bus conflict.
    outputs: IdFilter,
    /// Conflicting frames by output message (the profile's order).
    conflicts: Vec<u64>,
}

impl PlantOnBus {
    /// The plant on `bus`.
    pub fn new(plant: Plant, bus: Box<dyn Transport>) -> Self {
        let outputs = plant.profile().outputs();
        let ids: Vec<_> = outputs.iter().map(|m| m.id()).collect();
        Self {
            conflicts: vec![0; outputs.len()],
            outputs: IdFilter::only(&ids),
            plant,
            bus,
            errors: BusErrors::default(),
            log_failed: Arc::new(AtomicBool::new(false)),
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

    /// One tick at loop time `now_ns` with the loop's timing of it.
    pub fn step(
        &mut self,
        now_ns: u64,
        timing: TickTiming,
        log: &mut LogSink<LogRecord>,
    ) -> TickRecord {
        for _ in 0..MAX_FRAMES_PER_TICK {
            match self.bus.recv() {
                Ok(Some(received)) => match received.event {
                    Event::Frame(frame) if self.outputs.contains(frame.can_id()) => {
                        self.conflict(&frame, now_ns, log);
                    }
                    Event::Frame(frame) => {
                        self.plant.receive(&frame, now_ns);
                        log.send(LogRecord::FrameIn(now_ns, frame));
                    }
                    Event::Error(_) => self.plant.note_error_frames(1),
                },
                Ok(None) => break,
                Err(_) => {
                    self.errors.recv += 1;
                    break;
                }
            }
        }
        if self.bus.lost() {
            self.plant.raise(FaultBits::BUS_LOST);
        }
        if self.log_failed.load(Ordering::Relaxed) {
            self.plant.raise(FaultBits::LOG_WRITE_ERROR);
        }
        let (bus, errors) = (&mut self.bus, &mut self.errors);
        let record = self.plant.tick(now_ns, timing, &mut |frame| {
            if bus.send(frame).is_err() {
                errors.send += 1;
            }
            log.send(LogRecord::FrameOut(now_ns, *frame));
        });
        log.send(LogRecord::Tick(record));
        record
    }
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
        self.step(tick.wake_ns, TickTiming::from(tick), log);
        Flow::Continue
    }
}
