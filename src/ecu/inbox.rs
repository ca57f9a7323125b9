//! What the ECU reads and what it makes of it: the plant's output messages decoded, which
//! steering command each clock frame reflects (the round-trip meter), the run's samples, the
//! plant's faults and overruns, and the receive counts.

use std::sync::Arc;
use std::time::SystemTime;

use super::controller::GuardedPid;
use super::latency::{Applied, LatencyMeter};
use super::observer::Observer;
use super::outbox::SteerSent;
use super::records::{EcuLog, realtime_ns};
use crate::bus::quantity::{Output, OutputValues};
use crate::bus::{BusProfile, FaultBits};
use crate::can::Frame;
use crate::can::transport::{Event, Transport};
use crate::plant::{MAX_FRAMES_PER_TICK, PlantMode, faults_from_values};
use crate::rt::LogSink;

/// Where the session stands, as reading needs it.
#[derive(Debug, Clone, Copy)]
pub(super) struct ReadContext {
    /// While resetting: when the first Reset went out (CLOCK_REALTIME, ns), if it has.
    pub reset_ns: Option<u64>,
    /// The sequence number of the run's first steering command, once the run started.
    pub run_seq: Option<u64>,
}

/// What the ECU received and judged of it.
#[derive(Debug, Clone, Default)]
pub(super) struct ReceiveCounts {
    /// Frames received and decoded per output message of the profile.
    pub received: Vec<u64>,
    /// Frames that did not decode or had an unknown identifier.
    pub bad_frames: u64,
    /// `recv` calls that failed.
    pub recv_errors: u64,
    /// Error frames the bus reported.
    pub error_frames: u64,
    /// Fault bits in the status frames received during the run.
    pub plant_faults: FaultBits,
    /// Overruns the plant reported in its status frames during the run.
    pub plant_overruns: u64,
}

/// The ECU's reading side.
pub(super) struct Inbox {
    profile: Arc<BusProfile>,
    /// The clock message (ROLL_STATE on the default bus).
    clock: usize,
    /// The clock message carries the steering counter echo.
    round_trips: bool,
    latency: LatencyMeter,
    observer: Observer,
    counts: ReceiveCounts,
    /// Output message k has arrived.
    seen: Vec<bool>,
    last_echo: Option<u8>,
    idle_seen: bool,
    applied: Option<Applied>,
    /// The newest steering command sent, taken as applied when the clock message carries no
    /// echo.
    last_sent: Option<Applied>,
}

impl Inbox {
    /// The reader of `profile`'s output messages, `clock` the one whose frames are the run's
    /// clock, the run's samples held by `observer`. Without `can_reset` the plant counts as
    /// Idle from the start.
    pub(super) fn new(
        profile: Arc<BusProfile>,
        clock: usize,
        observer: Observer,
        can_reset: bool,
    ) -> Self {
        let n_out = profile.outputs().len();
        Self {
            round_trips: profile.outputs()[clock].carries(Output::SteerCounterEcho.index()),
            profile,
            clock,
            latency: LatencyMeter::new(),
            observer,
            counts: ReceiveCounts {
                received: vec![0; n_out],
                ..ReceiveCounts::default()
            },
            seen: vec![false; n_out],
            last_echo: None,
            idle_seen: !can_reset,
            applied: None,
            last_sent: None,
        }
    }

    /// Whether the clock message carries the steering counter echo.
    pub(super) fn measures_round_trips(&self) -> bool {
        self.round_trips
    }

    /// The round-trip latency meter.
    pub(super) fn latency(&self) -> &LatencyMeter {
        &self.latency
    }

    /// The run's samples so far.
    pub(super) fn observer(&self) -> &Observer {
        &self.observer
    }

    /// Ends reading: the run's samples.
    pub(super) fn into_observer(self) -> Observer {
        self.observer
    }

    /// The receive counts.
    pub(super) fn counts(&self) -> &ReceiveCounts {
        &self.counts
    }

    /// Whether every output message has arrived once.
    pub(super) fn all_seen(&self) -> bool {
        self.seen.iter().all(|&s| s)
    }

    /// Whether the clock message has arrived.
    pub(super) fn clock_seen(&self) -> bool {
        self.seen[self.clock]
    }

    /// The newest steering counter echo.
    pub(super) fn last_echo(&self) -> Option<u8> {
        self.last_echo
    }

    /// Whether a status frame received after the first Reset reported Idle (or the plant cannot
    /// be reset).
    pub(super) fn idle_seen(&self) -> bool {
        self.idle_seen
    }

    /// Notes the steering command `sent` of `angle` (rad) at rule tick `rule_tick`.
    pub(super) fn steer_sent(&mut self, sent: SteerSent, angle: f64, rule_tick: u64) {
        if self.round_trips {
            self.latency
                .sent(sent.seq, sent.counter, sent.ts, angle, rule_tick);
        }
        self.last_sent = Some(Applied {
            seq: sent.seq,
            angle,
            rule_tick,
            ambiguous: false,
        });
    }

    /// Reads what arrived on `bus` (at most [`MAX_FRAMES_PER_TICK`]), logging each frame; the
    /// clock frames' roll also goes to `pid`.
    pub(super) fn drain(
        &mut self,
        bus: &mut dyn Transport,
        ctx: ReadContext,
        mut pid: Option<&mut GuardedPid>,
        log: &mut LogSink<EcuLog>,
    ) {
        for _ in 0..MAX_FRAMES_PER_TICK {
            let received = match bus.recv() {
                Ok(Some(r)) => r,
                Ok(None) => break,
                Err(_) => {
                    self.counts.recv_errors += 1;
                    break;
                }
            };
            let ts = realtime_ns(received.timestamp.unwrap_or_else(SystemTime::now));
            match received.event {
                Event::Frame(frame) => {
                    log.send(EcuLog::In(ts, frame));
                    self.read(&frame, ts, ctx, pid.as_deref_mut());
                }
                Event::Error(_) => self.counts.error_frames += 1,
            }
        }
    }

    fn read(&mut self, frame: &Frame, ts: u64, ctx: ReadContext, pid: Option<&mut GuardedPid>) {
        let id = frame.can_id();
        let Some(k) = self.profile.outputs().iter().position(|m| m.id() == id) else {
            self.counts.bad_frames += 1;
            return;
        };
        let mut values = OutputValues::default();
        let profile = Arc::clone(&self.profile);
        let map = &profile.outputs()[k];
        if map.decode(frame, &mut values.0).is_err() {
            self.counts.bad_frames += 1;
            return;
        }
        self.seen[k] = true;
        self.counts.received[k] += 1;
        if map.carries(Output::Mode.index()) {
            self.on_status(&values, ts, ctx);
        }
        if k == self.clock {
            let counter = map
                .protected()
                .map(|p| (map.counter_of(frame).unwrap_or(0), p.modulo));
            if let Some(pid) = pid {
                pid.roll(
                    values.get(Output::RollAngle).to_radians(),
                    values.get(Output::RollRate).to_radians(),
                );
            }
            self.on_roll(&values, counter, ts, ctx);
        } else {
            self.observer.hold(&values);
        }
    }

    fn on_roll(
        &mut self,
        v: &OutputValues,
        counter: Option<(u64, u64)>,
        ts: u64,
        ctx: ReadContext,
    ) {
        let echo = v.get(Output::SteerCounterEcho);
        if echo.is_nan() {
            self.applied = self.last_sent;
        } else {
            let echo = echo as u64 as u8;
            self.last_echo = Some(echo);
            if let Some(a) = self.latency.echo(echo, ts) {
                self.applied = Some(a);
            }
        }
        if let (Some(run), Some(applied)) = (ctx.run_seq, self.applied)
            && applied.seq >= run
        {
            self.observer.clock(v, counter, &applied);
        }
    }

    fn on_status(&mut self, v: &OutputValues, ts: u64, ctx: ReadContext) {
        if let Some(reset_ns) = ctx.reset_ns
            && PlantMode::from_code(v.get(Output::Mode)) == Some(PlantMode::Idle)
            && ts >= reset_ns
        {
            self.idle_seen = true;
        }
        if self.observer.has_started() && !self.observer.is_complete() {
            self.counts.plant_faults |= faults_from_values(v);
            let overruns = v.get(Output::OverrunCount);
            if overruns.is_finite() && overruns > 0.0 {
                self.counts.plant_overruns += overruns as u64;
            }
        }
    }
}
