//! The ECU on a bus, as the real-time loop's tick handler (the counterpart of
//! [`crate::plant::PlantOnBus`]).

use std::sync::Arc;

use super::controller::{GuardedPid, PidSettings};
use super::inbox::{Inbox, ReadContext};
use super::latency::LatencyMeter;
use super::observer::Observer;
use super::outbox::Outbox;
use super::records::{EcuCounters, EcuLog};
use crate::bus::BusProfile;
use crate::bus::quantity::{Input, Output};
use crate::can::transport::{IdFilter, Transport};
use crate::maneuver::SteeringRule;
use crate::model::BarMode;
use crate::plant::run_command;
use crate::rt::{Flow, LogSink, Stalls, TickHandler, TickInfo};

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

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Listening,
    Resetting { since: u64, reset_ns: Option<u64> },
    Running { start: u64 },
    Finished,
    Failed(EcuError),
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
    phase: Phase,
    pid: Option<GuardedPid>,
    /// What it sends and when.
    outbox: Outbox,
    /// What it reads and judges, and the run's samples.
    inbox: Inbox,
    /// Sequence number of the run's first steering command.
    run_seq: Option<u64>,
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
        // A bus without a run command or a mode output (a vehicle's own database) cannot reset
        // the plant: the run starts from the state it is in.
        let can_reset = profile.input_message(Input::RunCommand).is_some()
            && profile.output_message(Output::Mode).is_some();
        Ok(Self {
            pid: plan.pid.map(|s| GuardedPid::new(s, plan.roll_timeout_s)),
            outbox: Outbox::new(Arc::clone(&profile), steer, tick_s, plan.speed, plan.bar),
            inbox: Inbox::new(
                Arc::clone(&profile),
                clock,
                Observer::new(sample_dt, last_index),
                can_reset,
            ),
            plan,
            bus,
            tick_s,
            phase: Phase::Listening,
            profile,
            run_seq: None,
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
        self.inbox.observer().is_complete()
    }

    /// Per input message, its gaps between consecutive sends of more than two periods (their
    /// ends on CLOCK_REALTIME, s).
    pub fn send_gaps(&self) -> Vec<Stalls> {
        self.outbox.send_gaps()
    }

    /// Whether the clock message carries the steering counter echo: without it the ECU cannot
    /// tell which command a sample reflects, and measures neither round trips nor steering lag.
    pub fn measures_round_trips(&self) -> bool {
        self.inbox.measures_round_trips()
    }

    /// The round-trip latency meter.
    pub fn latency(&self) -> &LatencyMeter {
        self.inbox.latency()
    }

    /// Frames sent so far of the profile's input message `k` (0 for no such message); what
    /// [`counters`](Self::counters) says, without copying them.
    pub fn sent(&self, k: usize) -> u64 {
        self.outbox.sent(k)
    }

    /// Frame and fault counts.
    pub fn counters(&self) -> EcuCounters {
        let (sent, send_errors) = self.outbox.counts();
        let r = self.inbox.counts();
        EcuCounters {
            sent,
            received: r.received.clone(),
            bad_frames: r.bad_frames,
            send_errors,
            recv_errors: r.recv_errors,
            error_frames: r.error_frames,
            plant_faults: r.plant_faults,
            plant_overruns: r.plant_overruns,
        }
    }

    /// Samples a complete run has (one per plant tick from 0 to the duration).
    pub fn expected_samples(&self) -> u64 {
        self.inbox.observer().last_index() + 1
    }

    /// The least and the most ticks by which the steering lagged the rule during the run.
    pub fn steer_lag_ticks(&self) -> Option<(i64, i64)> {
        self.inbox.observer().steer_lag_ticks()
    }

    /// Samples whose applied command came from an ambiguous echo.
    pub fn ambiguous_samples(&self) -> u64 {
        self.inbox.observer().ambiguous()
    }

    /// Clock frames (ROLL_STATE) lost during the run.
    pub fn lost_roll_frames(&self) -> u64 {
        self.inbox.observer().lost()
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
        self.inbox.into_observer().finish()
    }

    fn drain(&mut self, log: &mut LogSink<EcuLog>) {
        let reset_ns = match self.phase {
            Phase::Resetting { reset_ns, .. } => reset_ns,
            _ => None,
        };
        let ctx = ReadContext {
            reset_ns,
            run_seq: self.run_seq,
        };
        self.inbox
            .drain(self.bus.as_mut(), ctx, self.pid.as_mut(), log);
    }

    /// Sends the rule's angle at `rule_tick`; returns the command's sequence number.
    fn send_steer(&mut self, rule_tick: u64, log: &mut LogSink<EcuLog>) -> u64 {
        let angle = self.plan.rule.angle_at(rule_tick as f64 * self.tick_s);
        let sent = self
            .outbox
            .send_steer(angle.to_degrees(), self.bus.as_mut(), log);
        self.inbox.steer_sent(sent, angle, rule_tick);
        sent.seq
    }

    fn send_ctrl(&mut self, run: f64, release: u64, log: &mut LogSink<EcuLog>) -> u64 {
        self.outbox.send_ctrl(run, release, self.bus.as_mut(), log)
    }

    fn send_abar(&mut self, release: u64, log: &mut LogSink<EcuLog>) {
        if self.plan.bar != BarMode::Active || !self.plan.send_abar {
            return;
        }
        let Some(ticks) = self.outbox.bar_due(release) else {
            return;
        };
        let running = matches!(self.phase, Phase::Running { .. });
        let dt = ticks as f64 * self.tick_s;
        let torque = match &mut self.pid {
            Some(pid) => pid.torque(dt, running),
            None => [0.0; 2],
        };
        self.outbox
            .send_bar(torque, release, self.bus.as_mut(), log);
    }

    fn timed_out(&self, since: u64, release: u64) -> bool {
        (release - since) as f64 * self.tick_s > self.plan.connect_timeout_s
    }

    fn timeout_ms(&self) -> u64 {
        (self.plan.connect_timeout_s * 1e3).round() as u64
    }

    /// Ends the run: the last send gaps closed, then the Pause.
    fn finish(&mut self, release: u64, log: &mut LogSink<EcuLog>) -> Flow {
        self.outbox.close_send_gaps();
        self.send_ctrl(run_command::PAUSE, release, log);
        self.phase = Phase::Finished;
        Flow::Stop
    }

    fn step(&mut self, release: u64, log: &mut LogSink<EcuLog>) -> Flow {
        if self.phase == Phase::Listening {
            if let (Some(echo), 0) = (self.inbox.last_echo(), self.outbox.steers_sent()) {
                self.outbox.continue_steer_counter(echo);
            }
            if self.inbox.all_seen() {
                // Resetting sends this tick's frames.
                self.phase = Phase::Resetting {
                    since: release,
                    reset_ns: None,
                };
                self.outbox.schedule_from(release);
            } else if self.timed_out(0, release) {
                self.phase = Phase::Failed(EcuError::NoPlant(self.timeout_ms()));
                return Flow::Stop;
            } else {
                if self.inbox.clock_seen() {
                    self.send_steer(0, log);
                }
                return Flow::Continue;
            }
        }
        if let Phase::Resetting { since, reset_ns } = self.phase {
            if self.inbox.idle_seen() {
                self.phase = Phase::Running { start: release };
                self.progress = (None, release);
                self.outbox.schedule_from(release);
                self.send_ctrl(run_command::RUN, release, log);
                self.run_seq = Some(self.send_steer(0, log));
                self.send_abar(release, log);
                return Flow::Continue;
            }
            if self.timed_out(since, release) {
                self.phase = Phase::Failed(EcuError::NoReset(self.timeout_ms()));
                return Flow::Stop;
            }
            if self.outbox.ctrl_due(release) {
                let ts = self.send_ctrl(run_command::RESET, release, log);
                self.phase = Phase::Resetting {
                    since,
                    reset_ns: reset_ns.or(Some(ts)),
                };
            }
            self.send_steer(0, log);
            self.send_abar(release, log);
            return Flow::Continue;
        }
        if let Phase::Running { start } = self.phase {
            if self.inbox.observer().is_complete() {
                return self.finish(release, log);
            }
            let elapsed = release - start;
            // A plant whose loop skips releases runs behind the ECU's wall-clock releases, so
            // the end is when the last sample arrives, however late; only a plant that stops
            // answering ends the run early.
            let index = self.inbox.observer().latest_index();
            if index != self.progress.0 {
                self.progress = (index, release);
            }
            if self.timed_out(self.progress.1, release) {
                // The plant stopped answering: the run ends incomplete, and says when.
                self.lost_at_s = Some((self.progress.1 - start) as f64 * self.tick_s);
                return self.finish(release, log);
            }
            if self.outbox.ctrl_due(release) {
                self.send_ctrl(run_command::RUN, release, log);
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
