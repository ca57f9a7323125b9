//! The ECU on a bus, as the real-time loop's tick handler (the counterpart of
//! [`crate::plant::PlantOnBus`]).

use std::time::{SystemTime, UNIX_EPOCH};

use super::controller::{ActiveBarPid, PidSettings};
use super::latency::{Applied, LatencyMeter};
use super::observer::Observer;
use crate::can::CanId;
use crate::can::transport::{Event, IdFilter, Transport};
use crate::can::{
    AbarCmd, BarMode, BarState, CanMessage, Codec, FaultBits, Frame, Motion, PlantCtrl, PlantMode,
    PlantStatus, Position, RollState, RunCommand, SteerCmd, WheelLoads, e2e,
};
use crate::maneuver::SteeringRule;
use crate::plant::{MAX_FRAMES_PER_TICK, NO_STEER_YET};
use crate::rt::{Flow, LogSink, TickHandler, TickInfo};

/// What the ECU plays.
#[derive(Debug, Clone)]
pub struct EcuPlan {
    /// The steering rule.
    pub rule: SteeringRule,
    /// Speed set-point sent in PLANT_CTRL, m/s.
    pub speed: f64,
    /// Bar mode sent in PLANT_CTRL; ABAR_CMD is sent when it is `Active`.
    pub bar: BarMode,
    /// The active-bar controller, if any (needs `bar` Active).
    pub pid: Option<PidSettings>,
    /// Model time of the run, s: samples from 0 to this.
    pub duration_s: f64,
    /// How long to wait for the plant's frames, and then for its reset, s.
    pub connect_timeout_s: f64,
}

/// Why the ECU gave up before the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum EcuError {
    /// Not every output message of the plant arrived.
    #[error(
        "no plant on the bus: not every plant message (ROLL_STATE, WHEEL_LOADS, MOTION, POSITION, \
         BAR_STATE, PLANT_STATUS) arrived within {0} ms; is `rollplant run` running on this bus?"
    )]
    NoPlant(u64),
    /// The plant did not report Idle after PLANT_CTRL Reset.
    #[error(
        "the plant did not report Idle within {0} ms of PLANT_CTRL Reset (is another ECU driving it?)"
    )]
    NoReset(u64),
}

/// What the ECU logs: every frame with its CLOCK_REALTIME time, ns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EcuLog {
    /// A frame the ECU received (its receive timestamp).
    In(u64, Frame),
    /// A frame the ECU sent (the time just before sending).
    Out(u64, Frame),
}

/// The plant messages the ECU reads, in identifier order.
pub const PLANT_MESSAGES: [&str; 6] = [
    "ROLL_STATE",
    "WHEEL_LOADS",
    "MOTION",
    "POSITION",
    "BAR_STATE",
    "PLANT_STATUS",
];

/// The command messages the ECU sends.
pub const ECU_MESSAGES: [&str; 3] = ["STEER_CMD", "ABAR_CMD", "PLANT_CTRL"];

/// Frame and fault counts of a session.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EcuCounters {
    /// Frames sent per [`ECU_MESSAGES`].
    pub sent: [u64; 3],
    /// Frames received and decoded per [`PLANT_MESSAGES`].
    pub received: [u64; 6],
    /// Frames that did not decode (bad checksum, DLC, range) or had an unknown identifier.
    pub bad_frames: u64,
    /// `send` calls that failed (a full queue among them).
    pub send_errors: u64,
    /// `recv` calls that failed.
    pub recv_errors: u64,
    /// Error frames the bus reported.
    pub error_frames: u64,
    /// Fault bits in the PLANT_STATUS frames received during the run.
    pub plant_faults: FaultBits,
    /// Overruns the plant reported in PLANT_STATUS during the run.
    pub plant_overruns: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Listening,
    Resetting { since: u64, reset_ns: Option<u64> },
    Running { start: u64 },
    Finished,
    Failed(EcuError),
}

struct Ids {
    roll: u16,
    loads: u16,
    motion: u16,
    position: u16,
    bar: u16,
    status: u16,
}

/// Periods in ECU ticks, from the DBC.
struct Periods {
    tick_s: f64,
    ctrl: u64,
    abar: u64,
}

fn ticks<M: CanMessage>(codec: &Codec, tick_s: f64) -> u64 {
    ((codec.layout::<M>().period().as_secs_f64() / tick_s).round() as u64).max(1)
}

fn realtime_ns(t: SystemTime) -> u64 {
    t.duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

/// The ECU and its bus.
///
/// Each tick (the STEER_CMD period): read what arrived, then send what is due. The session runs
/// in three phases:
/// 1. *Listening* until every plant output message has arrived once (the plant is there and its
///    held values are known). From the first ROLL_STATE on, STEER_CMD goes out every tick at the
///    rule's first angle, its counter continuing from the plant's echo, so that the plant sees
///    one unbroken counter sequence and its steering does not time out while the ECU waits.
/// 2. *Resetting*: PLANT_CTRL Reset with the speed and bar mode (every 100 ms), STEER_CMD at the
///    rule's first angle (every tick), ABAR_CMD at zero torque when the bar is active, until a
///    PLANT_STATUS received after the first Reset reports Idle. A bus is FIFO per sender, so the
///    plant read the Reset before anything sent later.
/// 3. *Running* from release `R`: PLANT_CTRL Run, then STEER_CMD with `angle_at((r - R) * T)` at
///    release `r` (wall-clock releases, so a stall of the ECU loop does not put the steering
///    behind the plant, which runs on in real time), ABAR_CMD every 5 ms with the controller's
///    torque, PLANT_CTRL Run every 100 ms. The run's samples start with the first ROLL_STATE
///    that reflects the first STEER_CMD of the run (see [`LatencyMeter`]), which is the plant's
///    first model step after the Reset, except when the plant's tick falls between the ECU's
///    PLANT_CTRL and STEER_CMD sends of release `R`: then the samples start one step late (the
///    rule's first angle is sent in both phases, so the physics is the same; only the time
///    labels shift by one tick). Once the sample at the run's duration is closed, PLANT_CTRL
///    Pause freezes the plant and the loop stops. A plant that runs behind (its loop skipped
///    releases) gets the steering held at the rule's last angle until its last sample arrives;
///    one that sends no new sample for the connect timeout ends the run incomplete.
///
/// No allocation on the loop path: samples go into memory reserved by [`Observer`], the
/// latency meter is a fixed ring and histogram, and frames for the record go to the logging
/// thread through the bounded [`LogSink`].
pub struct EcuOnBus {
    plan: EcuPlan,
    codec: Codec,
    bus: Box<dyn Transport>,
    ids: Ids,
    periods: Periods,
    phase: Phase,
    pid: Option<ActiveBarPid>,
    latency: LatencyMeter,
    observer: Observer,
    counters: EcuCounters,
    /// Bit k: [`PLANT_MESSAGES`]`[k]` has arrived.
    seen: u8,
    last_echo: Option<u8>,
    idle_seen: bool,
    applied: Option<Applied>,
    /// Sequence number of the run's first STEER_CMD.
    run_seq: Option<u64>,
    seq: u64,
    steer_counter: u8,
    abar_counter: u8,
    next_ctrl: u64,
    next_abar: u64,
    last_abar: Option<u64>,
    roll: (f64, f64),
    /// The latest sample index of the run and the release it arrived at.
    progress: (Option<u64>, u64),
}

impl EcuOnBus {
    /// The ECU for `plan` on `bus`. Reserves the memory of the whole run here.
    pub fn new(plan: EcuPlan, codec: Codec, bus: Box<dyn Transport>) -> Self {
        let tick_s = codec.layout::<SteerCmd>().period().as_secs_f64();
        let sample_dt = codec.layout::<RollState>().period().as_secs_f64();
        let last_index = (plan.duration_s / sample_dt).round() as u64;
        let ids = Ids {
            roll: codec.layout::<RollState>().id(),
            loads: codec.layout::<WheelLoads>().id(),
            motion: codec.layout::<Motion>().id(),
            position: codec.layout::<Position>().id(),
            bar: codec.layout::<BarState>().id(),
            status: codec.layout::<PlantStatus>().id(),
        };
        let periods = Periods {
            tick_s,
            ctrl: ticks::<PlantCtrl>(&codec, tick_s),
            abar: ticks::<AbarCmd>(&codec, tick_s),
        };
        Self {
            pid: plan.pid.map(ActiveBarPid::new),
            plan,
            codec,
            bus,
            ids,
            periods,
            phase: Phase::Listening,
            latency: LatencyMeter::new(),
            observer: Observer::new(sample_dt, last_index),
            counters: EcuCounters::default(),
            seen: 0,
            last_echo: None,
            idle_seen: false,
            applied: None,
            run_seq: None,
            seq: 0,
            steer_counter: NO_STEER_YET,
            abar_counter: NO_STEER_YET,
            next_ctrl: 0,
            next_abar: 0,
            last_abar: None,
            roll: (0.0, 0.0),
            progress: (None, 0),
        }
    }

    /// The IDs the ECU reads.
    pub fn filter(codec: &Codec) -> IdFilter {
        let ids = [
            codec.layout::<RollState>().id(),
            codec.layout::<WheelLoads>().id(),
            codec.layout::<Motion>().id(),
            codec.layout::<Position>().id(),
            codec.layout::<BarState>().id(),
            codec.layout::<PlantStatus>().id(),
        ]
        .map(|id| CanId::standard(id).expect("DBC output IDs are 11-bit"));
        IdFilter::only(&ids)
    }

    /// Why the session failed, if it did.
    pub fn error(&self) -> Option<EcuError> {
        match self.phase {
            Phase::Failed(e) => Some(e),
            _ => None,
        }
    }

    /// Whether the run reached its duration.
    pub fn is_complete(&self) -> bool {
        self.observer.is_complete()
    }

    /// The round-trip latency meter.
    pub fn latency(&self) -> &LatencyMeter {
        &self.latency
    }

    /// Frame and fault counts.
    pub fn counters(&self) -> EcuCounters {
        self.counters
    }

    /// Samples a complete run has (one per plant tick from 0 to the duration).
    pub fn expected_samples(&self) -> u64 {
        self.observer.last_index() + 1
    }

    /// The least and the most ticks by which the steering lagged the rule during the run.
    pub fn steer_lag_ticks(&self) -> Option<(i64, i64)> {
        self.observer.steer_lag_ticks()
    }

    /// Samples whose applied command came from an ambiguous echo.
    pub fn ambiguous_samples(&self) -> u64 {
        self.observer.ambiguous()
    }

    /// ROLL_STATE frames lost during the run.
    pub fn lost_roll_frames(&self) -> u64 {
        self.observer.lost()
    }

    /// The transport.
    pub fn bus(&self) -> &dyn Transport {
        self.bus.as_ref()
    }

    /// The plan.
    pub fn plan(&self) -> &EcuPlan {
        &self.plan
    }

    /// Ends the session: the run's samples, one per plant tick.
    pub fn into_samples(self) -> Vec<crate::sim::Sample> {
        self.observer.finish()
    }

    fn drain(&mut self, log: &mut LogSink<EcuLog>) {
        for _ in 0..MAX_FRAMES_PER_TICK {
            let received = match self.bus.recv() {
                Ok(Some(r)) => r,
                Ok(None) => break,
                Err(_) => {
                    self.counters.recv_errors += 1;
                    break;
                }
            };
            let ts = realtime_ns(received.timestamp.unwrap_or_else(SystemTime::now));
            match received.event {
                Event::Frame(frame) => {
                    log.send(EcuLog::In(ts, frame));
                    self.read(&frame, ts);
                }
                Event::Error(_) => self.counters.error_frames += 1,
            }
        }
    }

    fn read(&mut self, frame: &Frame, ts: u64) {
        let id = frame.id();
        let ids = &self.ids;
        let slot = [
            ids.roll,
            ids.loads,
            ids.motion,
            ids.position,
            ids.bar,
            ids.status,
        ]
        .iter()
        .position(|&i| u32::from(i) == id);
        let ok = match slot {
            Some(0) => self
                .codec
                .decode::<RollState>(frame)
                .map(|m| self.on_roll(&m, ts)),
            Some(1) => self
                .codec
                .decode::<WheelLoads>(frame)
                .map(|m| self.observer.wheel_loads(&m)),
            Some(2) => self
                .codec
                .decode::<Motion>(frame)
                .map(|m| self.observer.motion(&m)),
            Some(3) => self
                .codec
                .decode::<Position>(frame)
                .map(|m| self.observer.position(&m)),
            Some(4) => self
                .codec
                .decode::<BarState>(frame)
                .map(|m| self.observer.bar_state(&m)),
            Some(5) => self
                .codec
                .decode::<PlantStatus>(frame)
                .map(|m| self.on_status(&m, ts)),
            _ => {
                self.counters.bad_frames += 1;
                return;
            }
        };
        match (ok, slot) {
            (Ok(()), Some(k)) => {
                self.seen |= 1 << k;
                self.counters.received[k] += 1;
            }
            _ => self.counters.bad_frames += 1,
        }
    }

    fn on_roll(&mut self, m: &RollState, ts: u64) {
        self.last_echo = Some(m.steer_echo);
        self.roll = (m.roll_angle, m.roll_rate);
        if let Some(a) = self.latency.echo(m.steer_echo, ts) {
            self.applied = Some(a);
        }
        if let (Some(run), Some(applied)) = (self.run_seq, self.applied)
            && applied.seq >= run
        {
            self.observer.roll(m, &applied);
        }
    }

    fn on_status(&mut self, m: &PlantStatus, ts: u64) {
        if let Phase::Resetting {
            reset_ns: Some(reset_ns),
            ..
        } = self.phase
            && m.mode == PlantMode::Idle
            && ts >= reset_ns
        {
            self.idle_seen = true;
        }
        if self.observer.has_started() && !self.observer.is_complete() {
            self.counters.plant_faults |= m.faults;
            self.counters.plant_overruns += u64::from(m.overrun_count);
        }
    }

    fn send(&mut self, frame: &Frame, slot: usize, log: &mut LogSink<EcuLog>) -> u64 {
        let ts = realtime_ns(SystemTime::now());
        if self.bus.send(frame).is_err() {
            self.counters.send_errors += 1;
        }
        self.counters.sent[slot] += 1;
        log.send(EcuLog::Out(ts, *frame));
        ts
    }

    fn send_steer(&mut self, rule_tick: u64, log: &mut LogSink<EcuLog>) -> u64 {
        let angle = self
            .plan
            .rule
            .angle_at(rule_tick as f64 * self.periods.tick_s);
        self.steer_counter = e2e::next_counter(self.steer_counter);
        let frame = self.codec.encode(&SteerCmd {
            road_wheel_angle: angle,
            counter: self.steer_counter,
        });
        let ts = self.send(&frame, 0, log);
        let seq = self.seq;
        self.latency
            .sent(seq, self.steer_counter, ts, angle, rule_tick);
        self.seq += 1;
        seq
    }

    fn send_ctrl(&mut self, run: RunCommand, log: &mut LogSink<EcuLog>) -> u64 {
        let frame = self.codec.encode(&PlantCtrl {
            run,
            speed_setpoint: self.plan.speed,
            bar_mode: self.plan.bar,
        });
        self.send(&frame, 2, log)
    }

    fn send_abar(&mut self, release: u64, log: &mut LogSink<EcuLog>) {
        if self.plan.bar != BarMode::Active || release < self.next_abar {
            return;
        }
        let running = matches!(self.phase, Phase::Running { .. });
        let dt = self
            .last_abar
            .map_or(self.periods.abar, |last| release - last) as f64
            * self.periods.tick_s;
        let torque = match (&mut self.pid, running) {
            (Some(pid), true) => pid.update(self.roll.0, self.roll.1, dt),
            _ => [0.0; 2],
        };
        self.abar_counter = e2e::next_counter(self.abar_counter);
        let frame = self.codec.encode(&AbarCmd {
            bar_torque_front: torque[0],
            bar_torque_rear: torque[1],
            counter: self.abar_counter,
        });
        self.send(&frame, 1, log);
        self.last_abar = Some(release);
        self.next_abar = release + self.periods.abar;
    }

    fn timed_out(&self, since: u64, release: u64) -> bool {
        (release - since) as f64 * self.periods.tick_s > self.plan.connect_timeout_s
    }

    fn timeout_ms(&self) -> u64 {
        (self.plan.connect_timeout_s * 1e3).round() as u64
    }

    fn step(&mut self, release: u64, log: &mut LogSink<EcuLog>) -> Flow {
        if self.phase == Phase::Listening {
            if let (Some(echo), 0) = (self.last_echo, self.seq) {
                self.steer_counter = echo;
            }
            if self.seen == (1 << PLANT_MESSAGES.len()) - 1 {
                // Resetting sends this tick's frames.
                self.phase = Phase::Resetting {
                    since: release,
                    reset_ns: None,
                };
                self.next_ctrl = release;
                self.next_abar = release;
            } else if self.timed_out(0, release) {
                self.phase = Phase::Failed(EcuError::NoPlant(self.timeout_ms()));
                return Flow::Stop;
            } else {
                if self.last_echo.is_some() {
                    self.send_steer(0, log);
                }
                return Flow::Continue;
            }
        }
        if let Phase::Resetting { since, reset_ns } = self.phase {
            if self.idle_seen {
                self.phase = Phase::Running { start: release };
                self.progress = (None, release);
                self.send_ctrl(RunCommand::Run, log);
                self.next_ctrl = release + self.periods.ctrl;
                self.next_abar = release;
                self.run_seq = Some(self.send_steer(0, log));
                self.send_abar(release, log);
                return Flow::Continue;
            }
            if self.timed_out(since, release) {
                self.phase = Phase::Failed(EcuError::NoReset(self.timeout_ms()));
                return Flow::Stop;
            }
            if release >= self.next_ctrl {
                let ts = self.send_ctrl(RunCommand::Reset, log);
                self.phase = Phase::Resetting {
                    since,
                    reset_ns: reset_ns.or(Some(ts)),
                };
                self.next_ctrl = release + self.periods.ctrl;
            }
            self.send_steer(0, log);
            self.send_abar(release, log);
            return Flow::Continue;
        }
        if let Phase::Running { start } = self.phase {
            if self.observer.is_complete() {
                self.send_ctrl(RunCommand::Pause, log);
                self.phase = Phase::Finished;
                return Flow::Stop;
            }
            let elapsed = release - start;
            // A plant whose loop skips releases runs behind the ECU's wall-clock releases, so
            // the end is when the last sample arrives, however late; only a plant that stops
            // answering ends the run early.
            let index = self.observer.latest_index();
            if index != self.progress.0 {
                self.progress = (index, release);
            }
            if self.timed_out(self.progress.1, release) {
                self.send_ctrl(RunCommand::Pause, log);
                self.phase = Phase::Finished;
                return Flow::Stop;
            }
            if release >= self.next_ctrl {
                self.send_ctrl(RunCommand::Run, log);
                self.next_ctrl = release + self.periods.ctrl;
            }
            self.send_steer(elapsed, log);
            self.send_abar(release, log);
            return Flow::Continue;
        }
        Flow::Stop
    }
}

impl TickHandler<EcuLog> for EcuOnBus {
    fn tick(&mut self, tick: &TickInfo, log: &mut LogSink<EcuLog>) -> Flow {
        self.drain(log);
        self.step(tick.release, log)
    }
}
