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
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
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

impl TickHandler<LogRecord> for PlantOnBus {
    fn tick(&mut self, tick: &TickInfo, log: &mut LogSink<LogRecord>) -> Flow {
        let timing = TickTiming {
            overrun: tick.overrun(),
            lateness_ns: tick.lateness_ns,
        };
        self.step(tick.wake_ns, timing, log);
        Flow::Continue
    }
}

/// The work of one tick of a bench on the in-process virtual bus, for `rollplant jitter`: an ECU
/// endpoint sends STEER_CMD along paper-fig5 (repeated every 8 s) at 75 km/h with the passive
/// bar, the plant reads it, steps and publishes, and the ECU drains what the plant sent.
pub fn virtual_bench_workload() -> anyhow::Result<crate::rt::jitter::Workload> {
    use crate::bus::quantity::{Input, InputValues};
    use crate::can::transport::{IdFilter, VirtualBus};
    let profile = std::sync::Arc::new(crate::bus::BusProfile::embedded()?);
    let plant = super::run::plant_from(
        std::sync::Arc::clone(&profile),
        None,
        None,
        Some(75.0),
        Some(crate::model::BarMode::Passive),
    )?;
    let channel = format!("rollplant-jitter-{}", std::process::id());
    let bus = VirtualBus::open(Some(&channel), &super::run::command_filter(&profile));
    let mut ecu = VirtualBus::open(Some(&channel), &IdFilter::all());
    let steer = profile
        .input_message(Input::RoadWheelAngle)
        .map(|k| profile.inputs()[k].clone())
        .ok_or_else(|| anyhow::anyhow!("the default profile maps no steering input"))?;
    let rule = crate::maneuver::named("paper-fig5").expect("shipped rule");
    let mut on_bus = PlantOnBus::new(plant, Box::new(bus));
    let mut log = LogSink::none();
    let mut counter = 0u64;
    let mut values = InputValues::default();
    Ok(Box::new(move |tick: &TickInfo| {
        counter = counter.wrapping_add(1);
        let t = (tick.model_time_ns() % 8_000_000_000) as f64 * 1e-9;
        values.set(Input::RoadWheelAngle, rule.angle_at(t).to_degrees());
        let _ = ecu.send(&steer.encode(&values.0, counter, 0));
        let timing = TickTiming {
            overrun: tick.overrun(),
            lateness_ns: tick.lateness_ns,
        };
        on_bus.step(tick.wake_ns, timing, &mut log);
        while let Ok(Some(_)) = ecu.recv() {}
    }))
}
