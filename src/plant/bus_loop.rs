//! The plant on a bus, as the real-time loop's tick handler.

use super::core::{Plant, TickRecord, TickTiming};
use crate::can::Frame;
use crate::can::transport::{Event, Transport};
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
}

impl PlantOnBus {
    /// The plant on `bus`.
    pub fn new(plant: Plant, bus: Box<dyn Transport>) -> Self {
        Self {
            plant,
            bus,
            errors: BusErrors::default(),
        }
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
