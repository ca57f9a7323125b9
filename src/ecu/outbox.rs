//! What the ECU sends and when: the commands it holds, each input message's schedule and counter,
//! the gaps between its sends, and its send counts.

use std::sync::Arc;
use std::time::SystemTime;

use super::records::{EcuLog, realtime_ns};
use crate::bus::BusProfile;
use crate::bus::quantity::{Input, InputValues};
use crate::can::transport::Transport;
use crate::model::BarMode;
use crate::plant::{NO_STEER_YET, bar_mode_code, run_command};
use crate::rt::{LogSink, StallLog, Stalls};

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

/// A steering command as it went out.
#[derive(Debug, Clone, Copy)]
pub(super) struct SteerSent {
    /// Its sequence number among the session's steering commands.
    pub seq: u64,
    /// The counter it carried.
    pub counter: u8,
    /// CLOCK_REALTIME just before the send, ns.
    pub ts: u64,
}

/// The ECU's sending side: one sender per input message of the profile, the command values
/// they encode, the control and bar schedules (in ECU ticks), and what was sent.
pub(super) struct Outbox {
    profile: Arc<BusProfile>,
    senders: Vec<Sender>,
    command: InputValues,
    /// The steering message (sent every tick).
    steer: usize,
    /// Steering commands sent so far.
    seq: u64,
    next_ctrl: u64,
    next_abar: u64,
    last_abar: Option<u64>,
    sent: Vec<u64>,
    send_errors: u64,
}

impl Outbox {
    /// The senders of `profile`'s input messages for a tick of `tick_s`, the steering message
    /// `steer`, holding the speed set-point `speed` (m/s) and the bar mode `bar`, zero bar
    /// torques and a Reset.
    pub(super) fn new(
        profile: Arc<BusProfile>,
        steer: usize,
        tick_s: f64,
        speed: f64,
        bar: BarMode,
    ) -> Self {
        let mut senders = profile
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
        senders[steer].counter = u64::from(NO_STEER_YET);
        let mut command = InputValues::default();
        command.set(Input::SpeedSetpoint, speed * 3.6);
        command.set(Input::BarMode, bar_mode_code(bar));
        command.set(Input::BarTorqueFront, 0.0);
        command.set(Input::BarTorqueRear, 0.0);
        command.set(Input::RunCommand, run_command::RESET);
        let n_in = profile.inputs().len();
        Self {
            profile,
            senders,
            command,
            steer,
            seq: 0,
            next_ctrl: 0,
            next_abar: 0,
            last_abar: None,
            sent: vec![0; n_in],
            send_errors: 0,
        }
    }

    /// Steering commands sent so far.
    pub(super) fn steers_sent(&self) -> u64 {
        self.seq
    }

    /// Frames sent so far of input message `k` (0 for no such message).
    pub(super) fn sent(&self, k: usize) -> u64 {
        self.sent.get(k).copied().unwrap_or(0)
    }

    /// Frames sent per input message, and the failed `send` calls.
    pub(super) fn counts(&self) -> (Vec<u64>, u64) {
        (self.sent.clone(), self.send_errors)
    }

    /// Per input message, its gaps between consecutive sends of more than two periods.
    pub(super) fn send_gaps(&self) -> Vec<Stalls> {
        self.senders.iter().map(|s| Stalls::of(&s.gaps)).collect()
    }

    /// The next steering command continues the counter from `echo` (the plant's echo of
    /// another sender's, before this ECU sent any).
    pub(super) fn continue_steer_counter(&mut self, echo: u8) {
        self.senders[self.steer].counter = u64::from(echo);
    }

    /// The control and bar messages are due from `release` on.
    pub(super) fn schedule_from(&mut self, release: u64) {
        self.next_ctrl = release;
        self.next_abar = release;
    }

    /// Whether the control messages are due at `release`.
    pub(super) fn ctrl_due(&self, release: u64) -> bool {
        release >= self.next_ctrl
    }

    fn send(&mut self, k: usize, bus: &mut dyn Transport, log: &mut LogSink<EcuLog>) -> u64 {
        let s = &mut self.senders[k];
        s.counter = s.counter.wrapping_add(1);
        let frame = self.profile.inputs()[k].encode(&self.command.0, s.counter, 0);
        let ts = realtime_ns(SystemTime::now());
        if bus.send(&frame).is_err() {
            self.send_errors += 1;
        }
        if let Some(last) = s.last_send_ns {
            s.gaps.record(ts, ts.saturating_sub(last), s.period_ns);
        }
        s.last_send_ns = Some(ts);
        self.sent[k] += 1;
        log.send(EcuLog::Out(ts, frame));
        ts
    }

    /// At the end of the run, before the Pause that ends the plant's need for them: the gap of
    /// each message that the Pause does not carry, from its last send to now, as one between
    /// sends. What the plant saw of a stall in the last ticks (a timeout the plant counts before
    /// the Pause) is then in the send gaps too.
    pub(super) fn close_send_gaps(&mut self) {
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

    /// Sends the steering command `angle_deg`.
    pub(super) fn send_steer(
        &mut self,
        angle_deg: f64,
        bus: &mut dyn Transport,
        log: &mut LogSink<EcuLog>,
    ) -> SteerSent {
        self.command.set(Input::RoadWheelAngle, angle_deg);
        let ts = self.send(self.steer, bus, log);
        let map = &self.profile.inputs()[self.steer];
        let counter = self.senders[self.steer].counter % map.protected().map_or(16, |p| p.modulo);
        let seq = self.seq;
        self.seq += 1;
        SteerSent {
            seq,
            counter: counter as u8,
            ts,
        }
    }

    /// Sends every control message (run command, speed, bar mode) with `run` at `release` and
    /// schedules the next; returns the time of the last send.
    pub(super) fn send_ctrl(
        &mut self,
        run: f64,
        release: u64,
        bus: &mut dyn Transport,
        log: &mut LogSink<EcuLog>,
    ) -> u64 {
        self.command.set(Input::RunCommand, run);
        let mut ts = realtime_ns(SystemTime::now());
        for k in 0..self.senders.len() {
            if self.senders[k].ctrl && k != self.steer {
                ts = self.send(k, bus, log);
            }
        }
        self.next_ctrl = release + self.ctrl_period();
        ts
    }

    /// When the bar torques are due at `release` (and the profile has a bar message): the ticks
    /// since their last send (one period before the first).
    pub(super) fn bar_due(&self, release: u64) -> Option<u64> {
        if release < self.next_abar {
            return None;
        }
        let period = self.bar_period()?;
        Some(self.last_abar.map_or(period, |last| release - last))
    }

    /// Sends the bar torques `torque` (front, rear, N·m) at `release` and schedules the next.
    pub(super) fn send_bar(
        &mut self,
        torque: [f64; 2],
        release: u64,
        bus: &mut dyn Transport,
        log: &mut LogSink<EcuLog>,
    ) {
        let Some(period) = self.bar_period() else {
            return;
        };
        self.command.set(Input::BarTorqueFront, torque[0]);
        self.command.set(Input::BarTorqueRear, torque[1]);
        for k in 0..self.senders.len() {
            if self.senders[k].bar && k != self.steer {
                self.send(k, bus, log);
            }
        }
        self.last_abar = Some(release);
        self.next_abar = release + period;
    }

    fn bar_period(&self) -> Option<u64> {
        self.senders
            .iter()
            .enumerate()
            .filter(|(k, s)| s.bar && *k != self.steer)
            .map(|(_, s)| s.period_ticks)
            .min()
    }

    fn ctrl_period(&self) -> u64 {
        self.senders
            .iter()
            .filter(|s| s.ctrl)
            .map(|s| s.period_ticks)
            .min()
            .unwrap_or(100)
    }
}
