//! The ECU on a bus, as the real-time loop's tick handler (the counterpart of
//! [`crate::plant::PlantOnBus`]).

use std::sync::Arc;
use std::time::{SystemTime, UNIX_EPOCH};

use super::controller::{GuardedPid, PidSettings};
use super::latency::{Applied, LatencyMeter};
use super::observer::Observer;
use crate::bus::quantity::{Input, InputValues, Output, OutputValues};
use crate::bus::{BusProfile, FaultBits};
use crate::can::Frame;
use crate::can::transport::{Event, IdFilter, Transport};
use crate::maneuver::SteeringRule;
use crate::model::BarMode;
use crate::plant::{
    MAX_FRAMES_PER_TICK, NO_STEER_YET, PlantMode, bar_mode_code, faults_from_values, run_command,
};
use crate::rt::{Flow, LogSink, StallLog, Stalls, TickHandler, TickInfo};

/// What the ECU plays.
#[derive(Debug, Clone)]
pub struct EcuPlan {
    /// The steering rule.
    pub rule: SteeringRule,
    /// Speed set-point sent to the plant, m/s.
    pub speed: f64,
    /// Bar mode sent to the plant; the bar torques are sent when it is `Active`.
    pub bar: BarMode,
    /// The active-bar controller, if any (needs `bar` Active).
    pub pid: Option<PidSettings>,
    /// Model time of the run, s: samples from 0 to this.
    pub duration_s: f64,
    /// How long to wait for the plant's frames, and then for its reset, s.
    pub connect_timeout_s: f64,
    /// Whether the ECU sends ABAR_CMD at all (with the active bar); `false` plays an ECU that
    /// has gone silent.
    pub send_abar: bool,
    /// The PID's fail-safe: when no new ROLL_STATE arrived for this long, s, it commands zero
    /// torque (the bar acts passively) and restarts once ROLL_STATE is back. `None` keeps
    /// controlling on the last roll it read (a weak ECU, for tests that must catch it).
    pub roll_timeout_s: Option<f64>,
}

/// Why the ECU gave up before the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum EcuError {
    /// Not every output message of the plant arrived.
    #[error(
        "no plant on the bus: not every output message of the bus profile arrived within {0} ms; \
         is `rollplant run` running on this bus with the same profile?"
    )]
    NoPlant(u64),
    /// The plant did not report Idle after a Reset command.
    #[error(
        "the plant did not report Idle within {0} ms of the Reset command (is another ECU driving it?)"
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

/// Frame and fault counts of a session.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct EcuCounters {
    /// Frames sent per input message of the profile.
    pub sent: Vec<u64>,
    /// Frames received and decoded per output message of the profile.
    pub received: Vec<u64>,
    /// Frames that did not decode (bad checksum, length, range) or had an unknown identifier.
    pub bad_frames: u64,
    /// `send` calls that failed (a full queue among them).
    pub send_errors: u64,
    /// `recv` calls that failed.
    pub recv_errors: u64,
    /// Error frames the bus reported.
    pub error_frames: u64,
    /// Fault bits in the status frames received during the run.
    pub plant_faults: FaultBits,
    /// Overruns the plant reported in its status frames during the run.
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

/// What each input message carries, its schedule in ECU ticks, and the gaps between its sends.
#[derive(Debug, Clone, Copy)]
struct Sender {
    ctrl: bool,
    bar: bool,
    period_ticks: u64,
    /// The period, ns: a gap of more than two is one of [`Sender::gaps`].
    period_ns: u64,
    counter: u64,
    /// CLOCK_REALTIME of the last send, ns.
    last_send_ns: Option<u64>,
    /// Gaps between consecutive sends of more than two periods: what a receiver sees of the
    /// ECU's stalls (a late wake-up, and a send late within its tick).
    gaps: StallLog,
}

fn realtime_ns(t: SystemTime) -> u64 {
    t.duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

/// The ECU and its bus.
///
/// Each tick (the period of the steering message, STEER_CMD on the default bus): read what
/// arrived, then send what is due. Message names below are the default bus's; with another
/// profile they are the messages that carry the same quantities (the clock message is the one
/// with `roll_angle_deg`, the status message the one with `mode`). The session runs in three
/// phases:
/// 1. *Listening* until every plant output message has arrived once (the plant is there and its
///    held values are known). From the first ROLL_STATE on, STEER_CMD goes out every tick at the
///    rule's first angle, its counter continuing from the plant's echo, so that the plant sees
///    one unbroken counter sequence and its steering does not time out while the ECU waits.
/// 2. *Resetting* (skipped on a bus without a run command or a mode output, such as a vehicle's
///    own database: the run then starts from the state the plant is in): PLANT_CTRL Reset with
///    the speed and bar mode (every 100 ms), STEER_CMD at the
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
/// Without `steer_counter_echo` on the clock message (a vehicle's database) the ECU takes the
/// newest steering command it sent as the one each sample reflects, and measures no latency.
///
/// Its loop runs the skip overrun policy ([`crate::rt::OverrunPolicy::Skip`]), not catch-up:
/// the steering follows the rule by wall clock ([`TickInfo::release`]), so after a stall of the
/// ECU the next command is the rule's angle at that instant; catching up would burst the missed,
/// already stale commands at the plant, where they count as a Flood. The plant is the one that
/// must keep model time on wall time.
///
/// No allocation on the loop path: samples go into memory reserved by [`Observer`], the
/// latency meter is a fixed ring and histogram, and frames for the record go to the logging
/// thread through the bounded [`LogSink`].
pub struct EcuOnBus {
    plan: EcuPlan,
    profile: Arc<BusProfile>,
    bus: Box<dyn Transport>,
    tick_s: f64,
    steer: usize,
    clock: usize,
    /// The clock message carries the steering counter echo ([`Self::measures_round_trips`]).
    round_trips: bool,
    senders: Vec<Sender>,
    command: InputValues,
    phase: Phase,
    pid: Option<GuardedPid>,
    latency: LatencyMeter,
    observer: Observer,
    counters: EcuCounters,
    /// Output message k has arrived.
    seen: Vec<bool>,
    last_echo: Option<u8>,
    idle_seen: bool,
    applied: Option<Applied>,
    /// Sequence number of the run's first steering command.
    run_seq: Option<u64>,
    /// The newest steering command sent, taken as applied when the clock message carries no
    /// echo.
    last_sent: Option<Applied>,
    seq: u64,
    next_ctrl: u64,
    next_abar: u64,
    last_abar: Option<u64>,
    /// The latest sample index of the run and the release it arrived at.
    progress: (Option<u64>, u64),
    /// Run time at which the plant's last new frame arrived, when it then fell silent, s.
    lost_at_s: Option<f64>,
}

impl EcuOnBus {
    /// The ECU for `plan` on `bus`, speaking `profile`. Reserves the memory of the whole run
    /// here. The profile must map the road-wheel angle (the ECU steers) and the roll angle
    /// (its frames are the run's clock).
    pub fn new(
        plan: EcuPlan,
        profile: Arc<BusProfile>,
        bus: Box<dyn Transport>,
    ) -> anyhow::Result<Self> {
        let need = |what: &str| {
            anyhow::anyhow!(
                "the bus profile {} maps no {what}: the ECU needs it",
                profile.file()
            )
        };
        let steer = profile
            .input_message(Input::RoadWheelAngle)
            .ok_or_else(|| need("road_wheel_angle_deg input"))?;
        let clock = profile
            .output_message(Output::RollAngle)
            .ok_or_else(|| need("roll_angle_deg output"))?;
        let tick_s = profile.inputs()[steer].period().as_secs_f64();
        let sample_dt = profile.outputs()[clock].period().as_secs_f64();
        // Sample k is the state after the run's k-th step, at (k + 1) * dt: the last is at the
        // run's duration.
        let last_index = ((plan.duration_s / sample_dt).round() as u64).saturating_sub(1);
        let senders = profile
            .inputs()
            .iter()
            .map(|m| {
                let carries = |q: Input| m.carries(q.index());
                let period_ticks = ((m.period().as_secs_f64() / tick_s).round() as u64).max(1);
                Sender {
                    ctrl: carries(Input::RunCommand)
                        || carries(Input::SpeedSetpoint)
                        || carries(Input::BarMode),
                    bar: carries(Input::BarTorqueFront) || carries(Input::BarTorqueRear),
                    period_ticks,
                    period_ns: (period_ticks as f64 * tick_s * 1e9) as u64,
                    // The first frame carries counter 0.
                    counter: u64::MAX,
                    last_send_ns: None,
                    gaps: StallLog::default(),
                }
            })
            .collect::<Vec<_>>();
        let mut command = InputValues::default();
        command.set(Input::SpeedSetpoint, plan.speed * 3.6);
        command.set(Input::BarMode, bar_mode_code(plan.bar));
        command.set(Input::BarTorqueFront, 0.0);
        command.set(Input::BarTorqueRear, 0.0);
        command.set(Input::RunCommand, run_command::RESET);
        let mut senders = senders;
        senders[steer].counter = u64::from(NO_STEER_YET);
        let (n_in, n_out) = (profile.inputs().len(), profile.outputs().len());
        // A bus without a run command or a mode output (a vehicle's own database) cannot reset
        // the plant: the run starts from the state it is in.
        let can_reset = profile.input_message(Input::RunCommand).is_some()
            && profile.output_message(Output::Mode).is_some();
        Ok(Self {
            pid: plan.pid.map(|s| GuardedPid::new(s, plan.roll_timeout_s)),
            plan,
            bus,
            tick_s,
            steer,
            clock,
            round_trips: profile.outputs()[clock].carries(Output::SteerCounterEcho.index()),
            senders,
            command,
            phase: Phase::Listening,
            latency: LatencyMeter::new(),
            observer: Observer::new(sample_dt, last_index),
            counters: EcuCounters {
                sent: vec![0; n_in],
                received: vec![0; n_out],
                ..EcuCounters::default()
            },
            seen: vec![false; n_out],
            profile,
            last_echo: None,
            idle_seen: !can_reset,
            applied: None,
            run_seq: None,
            last_sent: None,
            seq: 0,
            next_ctrl: 0,
            next_abar: 0,
            last_abar: None,
            progress: (None, 0),
            lost_at_s: None,
        })
    }

    /// The IDs the ECU reads: the profile's output messages.
    pub fn filter(profile: &BusProfile) -> IdFilter {
        let ids: Vec<_> = profile.outputs().iter().map(|m| m.id()).collect();
        IdFilter::only(&ids)
    }

    /// The ECU's tick, s: the period of the steering message.
    pub fn tick_s(&self) -> f64 {
        self.tick_s
    }

    /// The bus profile.
    pub fn profile(&self) -> &BusProfile {
        &self.profile
    }

    /// Why the session failed, if it did.
    pub fn error(&self) -> Option<EcuError> {
        match self.phase {
            Phase::Failed(e) => Some(e),
            _ => None,
        }
    }

    /// When the plant was lost (its last new frame, in run time, s), if it fell silent mid-run
    /// for the connect timeout.
    pub fn plant_lost_at_s(&self) -> Option<f64> {
        self.lost_at_s
    }

    /// Whether the run reached its duration.
    pub fn is_complete(&self) -> bool {
        self.observer.is_complete()
    }

    /// Per input message, its gaps between consecutive sends of more than two periods (their
    /// ends on CLOCK_REALTIME, s).
    pub fn send_gaps(&self) -> Vec<Stalls> {
        self.senders.iter().map(|s| Stalls::of(&s.gaps)).collect()
    }

    /// Whether the clock message carries the steering counter echo: without it the ECU cannot
    /// tell which command a sample reflects, and measures neither round trips nor steering lag.
    pub fn measures_round_trips(&self) -> bool {
        self.round_trips
    }

    /// The round-trip latency meter.
    pub fn latency(&self) -> &LatencyMeter {
        &self.latency
    }

    /// Frames sent so far of the profile's input message `k` (0 for no such message); what
    /// [`counters`](Self::counters) says, without copying them.
    pub fn sent(&self, k: usize) -> u64 {
        self.counters.sent.get(k).copied().unwrap_or(0)
    }

    /// Frame and fault counts.
    pub fn counters(&self) -> EcuCounters {
        self.counters.clone()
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

    /// Clock frames (ROLL_STATE) lost during the run.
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
        let id = frame.can_id();
        let Some(k) = self.profile.outputs().iter().position(|m| m.id() == id) else {
            self.counters.bad_frames += 1;
            return;
        };
        let mut values = OutputValues::default();
        let profile = Arc::clone(&self.profile);
        let map = &profile.outputs()[k];
        if map.decode(frame, &mut values.0).is_err() {
            self.counters.bad_frames += 1;
            return;
        }
        self.seen[k] = true;
        self.counters.received[k] += 1;
        if map.carries(Output::Mode.index()) {
            self.on_status(&values, ts);
        }
        if k == self.clock {
            let counter = map
                .protected()
                .map(|p| (map.counter_of(frame).unwrap_or(0), p.modulo));
            self.on_roll(&values, counter, ts);
        } else {
            self.observer.hold(&values);
        }
    }

    fn on_roll(&mut self, v: &OutputValues, counter: Option<(u64, u64)>, ts: u64) {
        let echo = v.get(Output::SteerCounterEcho);
        if let Some(pid) = &mut self.pid {
            pid.roll(
                v.get(Output::RollAngle).to_radians(),
                v.get(Output::RollRate).to_radians(),
            );
        }
        if echo.is_nan() {
            self.applied = self.last_sent;
        } else {
            let echo = echo as u64 as u8;
            self.last_echo = Some(echo);
            if let Some(a) = self.latency.echo(echo, ts) {
                self.applied = Some(a);
            }
        }
        if let (Some(run), Some(applied)) = (self.run_seq, self.applied)
            && applied.seq >= run
        {
            self.observer.clock(v, counter, &applied);
        }
    }

    fn on_status(&mut self, v: &OutputValues, ts: u64) {
        if let Phase::Resetting {
            reset_ns: Some(reset_ns),
            ..
        } = self.phase
            && PlantMode::from_code(v.get(Output::Mode)) == Some(PlantMode::Idle)
            && ts >= reset_ns
        {
            self.idle_seen = true;
        }
        if self.observer.has_started() && !self.observer.is_complete() {
            self.counters.plant_faults |= faults_from_values(v);
            let overruns = v.get(Output::OverrunCount);
            if overruns.is_finite() && overruns > 0.0 {
                self.counters.plant_overruns += overruns as u64;
            }
        }
    }

    fn send(&mut self, k: usize, log: &mut LogSink<EcuLog>) -> u64 {
        let s = &mut self.senders[k];
        s.counter = s.counter.wrapping_add(1);
        let frame = self.profile.inputs()[k].encode(&self.command.0, s.counter, 0);
        let ts = realtime_ns(SystemTime::now());
        if self.bus.send(&frame).is_err() {
            self.counters.send_errors += 1;
        }
        if let Some(last) = s.last_send_ns {
            s.gaps.record(ts, ts.saturating_sub(last), s.period_ns);
        }
        s.last_send_ns = Some(ts);
        self.counters.sent[k] += 1;
        log.send(EcuLog::Out(ts, frame));
        ts
    }

    /// At the end of the run, before the Pause that ends the plant's need for them: the gap of
    /// each message that the Pause does not carry, from its last send to now, as one between
    /// sends. What the plant saw of a stall in the last ticks (a timeout the plant counts before
    /// the Pause) is then in the send gaps too.
    fn close_send_gaps(&mut self) {
        let ts = realtime_ns(SystemTime::now());
        for (k, s) in self.senders.iter_mut().enumerate() {
            if s.ctrl && k != self.steer {
                continue;
            }
            if let Some(last) = s.last_send_ns {
                s.gaps.record(ts, ts.saturating_sub(last), s.period_ns);
            }
        }
    }

    fn send_steer(&mut self, rule_tick: u64, log: &mut LogSink<EcuLog>) -> u64 {
        let angle = self.plan.rule.angle_at(rule_tick as f64 * self.tick_s);
        self.command.set(Input::RoadWheelAngle, angle.to_degrees());
        let ts = self.send(self.steer, log);
        let map = &self.profile.inputs()[self.steer];
        let counter = self.senders[self.steer].counter % map.protected().map_or(16, |p| p.modulo);
        let seq = self.seq;
        if self.round_trips {
            self.latency.sent(seq, counter as u8, ts, angle, rule_tick);
        }
        self.last_sent = Some(Applied {
            seq,
            angle,
            rule_tick,
            ambiguous: false,
        });
        self.seq += 1;
        seq
    }

    /// Sends every control message (run command, speed, bar mode) with `run`; returns the time
    /// of the last send.
    fn send_ctrl(&mut self, run: f64, log: &mut LogSink<EcuLog>) -> u64 {
        self.command.set(Input::RunCommand, run);
        let mut ts = realtime_ns(SystemTime::now());
        for k in 0..self.senders.len() {
            if self.senders[k].ctrl && k != self.steer {
                ts = self.send(k, log);
            }
        }
        ts
    }

    fn send_abar(&mut self, release: u64, log: &mut LogSink<EcuLog>) {
        if self.plan.bar != BarMode::Active || release < self.next_abar {
            return;
        }
        let period = self
            .senders
            .iter()
            .enumerate()
            .filter(|(k, s)| s.bar && *k != self.steer)
            .map(|(_, s)| s.period_ticks)
            .min();
        let Some(period) = period else {
            return;
        };
        if !self.plan.send_abar {
            return;
        }
        let running = matches!(self.phase, Phase::Running { .. });
        let dt = self.last_abar.map_or(period, |last| release - last) as f64 * self.tick_s;
        let torque = match &mut self.pid {
            Some(pid) => pid.torque(dt, running),
            None => [0.0; 2],
        };
        self.command.set(Input::BarTorqueFront, torque[0]);
        self.command.set(Input::BarTorqueRear, torque[1]);
        for k in 0..self.senders.len() {
            if self.senders[k].bar && k != self.steer {
                self.send(k, log);
            }
        }
        self.last_abar = Some(release);
        self.next_abar = release + period;
    }

    fn ctrl_period(&self) -> u64 {
        self.senders
            .iter()
            .filter(|s| s.ctrl)
            .map(|s| s.period_ticks)
            .min()
            .unwrap_or(100)
    }

    fn timed_out(&self, since: u64, release: u64) -> bool {
        (release - since) as f64 * self.tick_s > self.plan.connect_timeout_s
    }

    fn timeout_ms(&self) -> u64 {
        (self.plan.connect_timeout_s * 1e3).round() as u64
    }

    fn step(&mut self, release: u64, log: &mut LogSink<EcuLog>) -> Flow {
        if self.phase == Phase::Listening {
            if let (Some(echo), 0) = (self.last_echo, self.seq) {
                self.senders[self.steer].counter = u64::from(echo);
            }
            if self.seen.iter().all(|&s| s) {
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
                if self.seen[self.clock] {
                    self.send_steer(0, log);
                }
                return Flow::Continue;
            }
        }
        if let Phase::Resetting { since, reset_ns } = self.phase {
            if self.idle_seen {
                self.phase = Phase::Running { start: release };
                self.progress = (None, release);
                self.send_ctrl(run_command::RUN, log);
                self.next_ctrl = release + self.ctrl_period();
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
                let ts = self.send_ctrl(run_command::RESET, log);
                self.phase = Phase::Resetting {
                    since,
                    reset_ns: reset_ns.or(Some(ts)),
                };
                self.next_ctrl = release + self.ctrl_period();
            }
            self.send_steer(0, log);
            self.send_abar(release, log);
            return Flow::Continue;
        }
        if let Phase::Running { start } = self.phase {
            if self.observer.is_complete() {
                self.close_send_gaps();
                self.send_ctrl(run_command::PAUSE, log);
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
                // The plant stopped answering: the run ends incomplete, and says when.
                self.lost_at_s = Some((self.progress.1 - start) as f64 * self.tick_s);
                self.close_send_gaps();
                self.send_ctrl(run_command::PAUSE, log);
                self.phase = Phase::Finished;
                return Flow::Stop;
            }
            if release >= self.next_ctrl {
                self.send_ctrl(run_command::RUN, log);
                self.next_ctrl = release + self.ctrl_period();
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
