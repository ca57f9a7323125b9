//! The rest of the vehicle on the bus: which of a DBC's messages a restbus sends for the nodes
//! that are not at the bench, and when (the DBC's interaction-layer attributes, [`crate::can::SendSpec`],
//! with the profile's overrides).
//!
//! A profile's `[restbus]` names what to send: `nodes = [...]` (every message those nodes
//! transmit) and `messages = [...]`, less `exclude = [...]`; or `ecu_node = "X"`: every message
//! not sent by X. Either way a message the plant maps (its outputs, and the ECU's commands it
//! reads) is never the restbus's. `[restbus.message."NAME"]` overrides `period_s`, `send`
//! (`cyclic`, `on_event`, `cyclic_and_on_event`, `not_sent`) and `start_delay_s`.
//!
//! A signal's value is its `GenSigStartValue` unless `[restbus.values]` gives a constant
//! (physical, or a value-table name) or a plant quantity, `{ quantity = "speed_kmh", factor,
//! offset }` (signal = factor * quantity + offset, in the quantity's edge unit): a wheel-speed or
//! engine-speed message of the car that follows the plant. Such a message is written afresh at
//! every frame; one sent on event (or cyclic and on event) goes out when its bytes change:
//! at once, or `GenMsgDelayTime` after its previous frame if that is later, and then
//! `GenMsgNrOfRepetition` more times at that gap.
//!
//! [`Schedule::plan`] checks it all at load, in durations; [`Sender`] runs it on the loop's
//! ticks: a cyclic message goes out every period from its start tick, and a message with no
//! `GenMsgStartDelayTime` starts at a phase spread over its period (the k-th message of a period
//! at tick k, modulo the period), so that the 10 ms messages of a DBC do not all go out in one
//! tick; the most frames any tick sends is [`Sender::busiest_tick`].

use std::collections::BTreeMap;
use std::time::Duration;

use serde::Deserialize;

use super::message_map::Protected;
use super::quantity::{Output, OutputValues};
use crate::can::SignalLayout;
use crate::can::dbc::{Database, MessageDef};
use crate::can::{CanId, FD_MAX_LEN, Frame, SendKind};

/// `[restbus]` of a bus profile.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RestbusSpec {
    /// Every message these DBC nodes transmit.
    #[serde(default)]
    pub nodes: Vec<String>,
    /// These messages, by name.
    #[serde(default)]
    pub messages: Vec<String>,
    /// Not these messages.
    #[serde(default)]
    pub exclude: Vec<String>,
    /// The node at the bench: every message it does not send (instead of `nodes`/`messages`).
    pub ecu_node: Option<String>,
    /// Per message, by name: what the profile says instead of the DBC.
    #[serde(default)]
    pub message: BTreeMap<String, MessageOverride>,
    /// Signal values instead of the DBC's start values, by `"Message.Signal"`: a number (the
    /// physical value, in the DBC's unit), the name of a `VAL_` table entry, or a plant quantity
    /// `{ quantity = "NAME", factor = F, offset = O }` (signal = F * quantity + O; F 1 and O 0
    /// by default).
    #[serde(default)]
    pub values: BTreeMap<String, toml::Value>,
}

/// `[restbus.message."NAME"]`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MessageOverride {
    /// The period, s (instead of `GenMsgCycleTime`).
    pub period_s: Option<f64>,
    /// How it is sent (instead of `GenMsgSendType`).
    pub send: Option<SendOverride>,
    /// When it first goes out, s after the start (instead of `GenMsgStartDelayTime`).
    pub start_delay_s: Option<f64>,
}

/// A send type a profile names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SendOverride {
    /// [`SendKind::Cyclic`].
    Cyclic,
    /// [`SendKind::OnEvent`].
    OnEvent,
    /// [`SendKind::CyclicAndOnEvent`].
    CyclicAndOnEvent,
    /// [`SendKind::NotSent`].
    NotSent,
}

impl From<SendOverride> for SendKind {
    fn from(s: SendOverride) -> Self {
        match s {
            SendOverride::Cyclic => Self::Cyclic,
            SendOverride::OnEvent => Self::OnEvent,
            SendOverride::CyclicAndOnEvent => Self::CyclicAndOnEvent,
            SendOverride::NotSent => Self::NotSent,
        }
    }
}

/// A restbus that cannot be built: the key and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("restbus.{key}: {reason}")]
pub struct RestbusError {
    /// The key under `[restbus]`.
    pub key: String,
    /// What is wrong.
    pub reason: String,
}

/// One message the restbus sends.
#[derive(Debug, Clone, PartialEq)]
pub struct Planned {
    /// Its name in the DBC.
    pub name: String,
    /// Its identifier.
    pub id: CanId,
    /// Sent as CAN FD, and with the bit-rate switch.
    pub fd: (bool, bool),
    /// How it is sent.
    pub kind: SendKind,
    /// Time between frames of a cyclic message (`None` for an event-only one).
    pub period: Option<Duration>,
    /// When its first frame goes out (`None`: at a phase the sender spreads over the period).
    pub start_delay: Option<Duration>,
    /// The least time between two of its frames (`GenMsgDelayTime`).
    pub min_gap: Duration,
    /// Frames an event sends (`GenMsgNrOfRepetition`).
    pub repetitions: u32,
    /// The frame's data bytes: each signal at its value ([`RestbusSpec::values`]), else its
    /// start value (`GenSigStartValue`), else 0; a multiplexed signal only where the
    /// multiplexor's value selects it.
    pub data: Vec<u8>,
    /// Its alive counter and checksum, from the profile's `[e2e]` entry for it (the profile
    /// fills this in after planning).
    pub protected: Option<Protected>,
    /// Its signals that carry plant quantities, written at every frame.
    pub live: Vec<Live>,
}

/// A restbus signal that carries a plant quantity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Live {
    /// Where the signal is in the frame.
    pub layout: SignalLayout,
    /// The quantity.
    pub quantity: Output,
    /// signal = factor * quantity + offset.
    pub factor: f64,
    /// See `factor`, in the signal's unit.
    pub offset: f64,
}

/// A `{ quantity = ..., factor = ..., offset = ... }` value.
fn live(
    t: &toml::Table,
    layout: SignalLayout,
    err: &dyn Fn(String) -> RestbusError,
) -> Result<Live, RestbusError> {
    if let Some(k) = t
        .keys()
        .find(|k| !["quantity", "factor", "offset"].contains(&k.as_str()))
    {
        return Err(err(format!(
            "unknown key `{k}` (a plant quantity takes quantity, factor, offset)"
        )));
    }
    let name = t
        .get("quantity")
        .and_then(toml::Value::as_str)
        .ok_or_else(|| err("a table value needs `quantity = \"NAME\"`".into()))?;
    let quantity = Output::from_name(name).ok_or_else(|| {
        err(format!(
            "`{name}` is no plant output quantity (`rollplant bus quantities` lists them)"
        ))
    })?;
    let number = |key: &str, default: f64| match t.get(key) {
        None => Ok(default),
        Some(v) => v
            .as_float()
            .or_else(|| v.as_integer().map(|i| i as f64))
            .filter(|x| x.is_finite())
            .ok_or_else(|| err(format!("`{key}` must be a finite number"))),
    };
    let factor = number("factor", 1.0)?;
    if factor == 0.0 {
        return Err(err(
            "`factor` 0 would send a constant: give the value instead".into(),
        ));
    }
    Ok(Live {
        layout,
        quantity,
        factor,
        offset: number("offset", 0.0)?,
    })
}

/// `m`'s data bytes with the values of `values` and the DBC's start values, and its signals
/// that carry plant quantities (at their start values in the bytes).
fn template(
    m: &MessageDef,
    values: &BTreeMap<String, toml::Value>,
) -> Result<(Vec<u8>, Vec<Live>), RestbusError> {
    let mut data = vec![0u8; m.frame_len()];
    let mut lives = Vec::new();
    let signals = m.signals();
    // Multiplexors first: a multiplexed signal is written only where its page is selected.
    let order = (0..signals.len())
        .filter(|&k| signals[k].is_multiplexor())
        .chain((0..signals.len()).filter(|&k| !signals[k].is_multiplexor()));
    for k in order {
        let s = &signals[k];
        if !m.is_present(k, &data) {
            continue;
        }
        let key = format!("{}.{}", m.name(), s.name());
        let err = |reason: String| RestbusError {
            key: format!("values.\"{key}\""),
            reason,
        };
        let l = s.layout();
        match values.get(&key) {
            Some(toml::Value::Table(_)) if s.is_multiplexor() => {
                return Err(err("a multiplexor cannot carry a plant quantity".into()));
            }
            Some(toml::Value::Table(t)) => {
                lives.push(live(t, l, &err)?);
                if let Some(raw) = s.start_raw() {
                    l.put_bits(&mut data, raw as i64 as u64);
                }
            }
            None => {
                if let Some(raw) = s.start_raw() {
                    l.put_bits(&mut data, raw as i64 as u64);
                }
            }
            Some(v @ (toml::Value::Float(_) | toml::Value::Integer(_))) => {
                let x = v
                    .as_float()
                    .or_else(|| v.as_integer().map(|i| i as f64))
                    .unwrap_or(0.0);
                if let Some((lo, hi)) = l.range().filter(|&(lo, hi)| !(lo..=hi).contains(&x)) {
                    return Err(err(format!(
                        "{x} {} is outside the signal's [{lo}, {hi}]",
                        s.unit()
                    )));
                }
                l.put(&mut data, x);
            }
            Some(toml::Value::String(name)) => {
                let Some(&(raw, _)) = s.value_names().iter().find(|(_, n)| n == name) else {
                    let names: Vec<&str> =
                        s.value_names().iter().map(|(_, n)| n.as_str()).collect();
                    return Err(err(if names.is_empty() {
                        format!("\"{name}\": the signal has no value table; give a number")
                    } else {
                        format!("\"{name}\" is none of {}", names.join(", "))
                    }));
                };
                l.put_bits(&mut data, raw as u64);
            }
            Some(other) => {
                return Err(err(format!(
                    "{other} is neither a number, a value's name nor a plant quantity"
                )));
            }
        }
    }
    Ok((data, lives))
}

/// The restbus's messages and when each goes out.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Schedule {
    /// The messages, in DBC order.
    pub messages: Vec<Planned>,
}

impl Schedule {
    /// The restbus `spec` asks for on `db`, leaving out the messages with the identifiers in
    /// `mapped` (the plant's own and the ECU's commands). Periods shorter than 0.1 ms (the
    /// fastest loop) are refused.
    pub fn plan(db: &Database, spec: &RestbusSpec, mapped: &[CanId]) -> Result<Self, RestbusError> {
        let err = |key: &str, reason: String| RestbusError {
            key: key.into(),
            reason,
        };
        let known_node = |n: &str| db.nodes().iter().any(|k| k == n);
        let known_message = |n: &str| db.messages().iter().any(|m| m.name() == n);
        if spec.ecu_node.is_some() && !(spec.nodes.is_empty() && spec.messages.is_empty()) {
            return Err(err(
                "ecu_node",
                "names the ECU's node: leave `nodes` and `messages` out (use `exclude`)".into(),
            ));
        }
        for (key, what, names, known) in [
            (
                "nodes",
                "node",
                &spec.nodes,
                &known_node as &dyn Fn(&str) -> bool,
            ),
            ("messages", "message", &spec.messages, &known_message),
            ("exclude", "message", &spec.exclude, &known_message),
        ] {
            if let Some(n) = names.iter().find(|n| !known(n)) {
                return Err(err(key, format!("the DBC has no {what} \"{n}\"")));
            }
        }
        if let Some(n) = spec.ecu_node.as_deref().filter(|n| !known_node(n)) {
            return Err(err("ecu_node", format!("the DBC has no node \"{n}\"")));
        }
        if let Some(n) = spec.message.keys().find(|n| !known_message(n)) {
            return Err(err(
                &format!("message.\"{n}\""),
                "the DBC has no such message".into(),
            ));
        }
        for key in spec.values.keys() {
            let known = key
                .split_once('.')
                .and_then(|(m, s)| db.message(m).ok()?.signal(s).ok())
                .is_some();
            if !known {
                return Err(err(
                    &format!("values.\"{key}\""),
                    "names no signal of the DBC (write \"Message.Signal\")".into(),
                ));
            }
        }
        let wanted = |name: &str, sender: Option<&str>| match &spec.ecu_node {
            Some(ecu) => sender != Some(ecu.as_str()),
            None => {
                spec.messages.iter().any(|m| m == name)
                    || sender.is_some_and(|s| spec.nodes.iter().any(|n| n == s))
            }
        };
        let mut messages = Vec::new();
        // Messages that cannot be scheduled as the DBC stands, named together.
        let mut unscheduled = Vec::new();
        for m in db.messages() {
            if !wanted(m.name(), m.transmitter())
                || spec.exclude.iter().any(|e| e == m.name())
                || mapped.contains(&m.id())
            {
                continue;
            }
            let over = spec.message.get(m.name());
            let key = format!("message.\"{}\"", m.name());
            let kind = match (over.and_then(|o| o.send), m.send().kind) {
                (Some(s), _) => SendKind::from(s),
                (None, Some(k)) => k,
                // No send type (or one of no known name) but a cycle time: cyclic.
                (None, None) if m.cycle_time().is_some() => SendKind::Cyclic,
                (None, None) => {
                    unscheduled.push(format!(
                        "{} ({})",
                        m.name(),
                        m.send().kind_name.as_deref().map_or(
                            "no GenMsgSendType, no GenMsgCycleTime".to_string(),
                            |n| format!("send type \"{n}\", which rollplant does not know")
                        )
                    ));
                    continue;
                }
            };
            if kind == SendKind::NotSent {
                continue;
            }
            let period = match over.and_then(|o| o.period_s) {
                Some(p) if p.is_finite() && (1e-4..=60.0).contains(&p) => {
                    Some(Duration::from_secs_f64(p))
                }
                Some(p) => {
                    return Err(err(
                        &format!("{key}.period_s"),
                        format!("{p} is outside [0.0001, 60] s"),
                    ));
                }
                None => m.cycle_time(),
            };
            if kind.is_cyclic() && period.is_none() {
                unscheduled.push(format!("{} (cyclic, no GenMsgCycleTime)", m.name()));
                continue;
            }
            let start_delay = match over.and_then(|o| o.start_delay_s) {
                Some(s) if s.is_finite() && (0.0..=60.0).contains(&s) => {
                    Some(Duration::from_secs_f64(s))
                }
                Some(s) => {
                    return Err(err(
                        &format!("{key}.start_delay_s"),
                        format!("{s} is outside [0, 60] s"),
                    ));
                }
                None => Some(m.send().start_delay).filter(|d| !d.is_zero()),
            };
            let (data, live) = template(m, &spec.values)?;
            messages.push(Planned {
                name: m.name().to_owned(),
                id: m.id(),
                fd: (m.is_fd(), m.bitrate_switch()),
                kind,
                period: period.filter(|_| kind.is_cyclic()),
                start_delay,
                min_gap: m.send().min_gap,
                repetitions: m.send().repetitions,
                data,
                protected: None,
                live,
            });
        }
        if !unscheduled.is_empty() {
            return Err(err(
                "message",
                format!(
                    "{} messages cannot be scheduled from the DBC: {}; give each a \
                     [restbus.message.\"NAME\"] with `send` and `period_s`, or `exclude` it",
                    unscheduled.len(),
                    unscheduled.join(", ")
                ),
            ));
        }
        Ok(Self { messages })
    }
}

/// What disturbs the restbus's frames (the plant's fault injector does); `k` is the message's
/// index in the [`Schedule`]. Every method must allocate nothing (the loop calls them).
pub trait Disturb {
    /// What message `k`'s live signals are written from: `values`, or the values held by a
    /// freeze.
    fn values_for<'a>(&'a mut self, k: usize, values: &'a OutputValues) -> &'a OutputValues;
    /// The factor message `k`'s period is scaled by now, if it is.
    fn period_scale(&self, k: usize) -> Option<f64>;
    /// Whether message `k`'s due frame goes out.
    fn sends(&self, k: usize) -> bool;
    /// The counter value message `k`'s frame carries, for its own next value `next`.
    fn counter(&mut self, k: usize, next: u64) -> u64;
    /// Damages message `k`'s sealed frame (its checksum, byte `checksum_byte`).
    fn damage(&mut self, k: usize, frame: &mut Frame, checksum_byte: Option<usize>);
}

/// No disturbance.
#[derive(Debug, Clone, Copy, Default)]
pub struct Undisturbed;

impl Disturb for Undisturbed {
    fn values_for<'a>(&'a mut self, _: usize, values: &'a OutputValues) -> &'a OutputValues {
        values
    }
    fn period_scale(&self, _: usize) -> Option<f64> {
        None
    }
    fn sends(&self, _: usize) -> bool {
        true
    }
    fn counter(&mut self, _: usize, next: u64) -> u64 {
        next
    }
    fn damage(&mut self, _: usize, _: &mut Frame, _: Option<usize>) {}
}

/// `frame` with `data` (of its length) instead of its bytes.
fn with_data(frame: &Frame, data: &[u8]) -> Frame {
    if frame.is_fd() {
        Frame::fd(frame.can_id(), data, frame.bitrate_switch())
    } else {
        Frame::classic(frame.can_id(), data)
    }
    .unwrap_or(*frame)
}

/// The restbus on a loop of period `tick`: each message's cycle in ticks, its counter of frames
/// sent. Nothing allocates after [`Sender::new`].
#[derive(Debug, Clone)]
pub struct Sender {
    frames: Vec<Frame>,
    /// Per message: ticks between frames (0: not cyclic), first tick.
    cycle: Vec<(u64, u64)>,
    /// Per message: frames of its start event still to send, and the tick the next may go.
    event: Vec<(u32, u64)>,
    min_gap: Vec<u64>,
    sent: Vec<u64>,
    /// Per message: frames due so far (its counter's source: a dropped frame's counter value is
    /// lost with it, as on a real bus).
    due: Vec<u64>,
    /// Per message: its counter and checksum, if protected.
    protected: Vec<Option<Protected>>,
    /// The signals that carry plant quantities, all messages', and per message its range.
    live: Vec<Live>,
    live_of: Vec<(usize, usize)>,
    /// Per message: sent on event when its bytes change (it has live signals and an event
    /// send type), its repetitions, its bytes as last sent (before counter and checksum) and
    /// the tick of its last frame.
    on_change: Vec<bool>,
    repetitions: Vec<u32>,
    last: Vec<Frame>,
    last_tick: Vec<Option<u64>>,
}

impl Sender {
    /// The schedule's messages on a loop of period `tick`. A message with no start delay of its
    /// own starts at a phase spread over its period: the k-th message of a period at tick k
    /// (modulo the period), so that no tick sends every message of one period.
    pub fn new(schedule: &Schedule, tick: Duration) -> Self {
        let ticks = |d: Duration| (d.as_secs_f64() / tick.as_secs_f64()).round() as u64;
        let mut of_period: BTreeMap<u64, u64> = BTreeMap::new();
        let mut cycle = Vec::with_capacity(schedule.messages.len());
        let mut event = Vec::with_capacity(schedule.messages.len());
        for m in &schedule.messages {
            let period = m.period.map_or(0, |p| ticks(p).max(1));
            let start = match m.start_delay {
                Some(d) => ticks(d),
                None => {
                    let k = of_period.entry(period).or_insert(0);
                    let phase = if period > 0 { *k % period } else { 0 };
                    *k += 1;
                    phase
                }
            };
            cycle.push((period, start));
            // An event message sends its start values once (with its repetitions) at its
            // start; a cyclic one's cycle does that.
            let repeats = if m.kind.is_cyclic() { 0 } else { m.repetitions };
            event.push((repeats, start));
        }
        let frames: Vec<Frame> = schedule
            .messages
            .iter()
            .map(|m| {
                let (fd, brs) = m.fd;
                if fd {
                    Frame::fd(m.id, &m.data, brs)
                } else {
                    Frame::classic(m.id, &m.data)
                }
                .expect("a DBC message's length fits its frame")
            })
            .collect();
        let mut live = Vec::new();
        let mut live_of = Vec::with_capacity(schedule.messages.len());
        for m in &schedule.messages {
            live_of.push((live.len(), live.len() + m.live.len()));
            live.extend_from_slice(&m.live);
        }
        Self {
            last: frames.clone(),
            frames,
            cycle,
            event,
            min_gap: schedule.messages.iter().map(|m| ticks(m.min_gap)).collect(),
            sent: vec![0; schedule.messages.len()],
            due: vec![0; schedule.messages.len()],
            protected: schedule.messages.iter().map(|m| m.protected).collect(),
            live,
            live_of,
            on_change: schedule
                .messages
                .iter()
                .map(|m| !m.live.is_empty() && m.kind.on_event())
                .collect(),
            repetitions: schedule.messages.iter().map(|m| m.repetitions).collect(),
            last_tick: vec![None; schedule.messages.len()],
        }
    }

    /// Message `k`'s template with its live signals at `values`, before counter and checksum.
    fn payload(&self, k: usize, values: &OutputValues) -> Frame {
        let template = self.frames[k];
        let (from, to) = self.live_of[k];
        if from == to {
            return template;
        }
        let n = template.len();
        let mut buf = [0u8; FD_MAX_LEN];
        buf[..n].copy_from_slice(template.data());
        for l in &self.live[from..to] {
            let v = values.get(l.quantity);
            if v.is_finite() {
                l.layout.put(&mut buf[..n], l.factor * v + l.offset);
            }
        }
        with_data(&template, &buf[..n])
    }

    /// Whether message `k` is due on its cycle at `tick`.
    fn cyclic_due(&self, k: usize, tick: u64) -> bool {
        let (period, start) = self.cycle[k];
        period > 0 && tick >= start && (tick - start).is_multiple_of(period)
    }

    /// Whether any frame is due at `tick` on a cycle or a pending event. An event a change of a
    /// live signal starts at `tick` itself is not foreseen (it depends on that tick's values), so
    /// `Plant::publishes_at`, with which a replay counts the silent ticks between two logged
    /// ones, does not see it ahead.
    pub fn any_due(&self, tick: u64) -> bool {
        (0..self.frames.len()).any(|k| {
            let (left, next) = self.event[k];
            self.cyclic_due(k, tick) || (left > 0 && tick >= next)
        })
    }

    /// Hands every frame due at `tick` to `send`, in the schedule's order, with the plant's
    /// output quantities `values` in the signals that carry them. A message sent on event
    /// whose bytes changed starts an event: a frame now, or its minimum gap after its last one,
    /// and its repetitions at that gap.
    ///
    /// Allocates nothing.
    pub fn send_due(&mut self, tick: u64, values: &OutputValues, send: &mut impl FnMut(&Frame)) {
        self.send_disturbed(tick, values, &mut Undisturbed, send);
    }

    /// [`send_due`](Self::send_due) with the frames disturbed as `inject` says (drop, freeze,
    /// counter, checksum, period; the plant's fault injector, for the restbus's message `k`
    /// under its own number). A dropped frame's counter value is lost with it. Allocates
    /// nothing.
    pub fn send_disturbed(
        &mut self,
        tick: u64,
        values: &OutputValues,
        inject: &mut impl Disturb,
        send: &mut impl FnMut(&Frame),
    ) {
        for k in 0..self.frames.len() {
            let f = k;
            let payload = self.payload(k, inject.values_for(f, values));
            if self.on_change[k] && payload.data() != self.last[k].data() {
                let earliest = self.last_tick[k].map_or(tick, |t| t + self.min_gap[k].max(1));
                self.event[k] = (self.repetitions[k] + 1, earliest.max(tick));
            }
            let (left, next) = self.event[k];
            let event = left > 0 && tick >= next;
            let cyclic = match inject.period_scale(f) {
                None => self.cyclic_due(k, tick),
                Some(factor) => {
                    let (period, start) = self.cycle[k];
                    let scaled = ((period as f64 * factor).round() as u64).max(1);
                    period > 0
                        && tick >= start
                        && self.last_tick[k].is_none_or(|t| tick >= t + scaled)
                }
            };
            if !(cyclic || event) {
                continue;
            }
            if event {
                self.event[k] = (left - 1, tick + self.min_gap[k].max(1));
            }
            self.last[k] = payload;
            self.last_tick[k] = Some(tick);
            let due = self.due[k];
            self.due[k] += 1;
            if !inject.sends(f) {
                continue;
            }
            let mut frame = payload;
            let mut checksum_byte = None;
            if let Some(p) = &self.protected[k] {
                // The payload with this frame's counter, sealed; on the stack.
                let n = payload.len();
                let mut buf = [0u8; FD_MAX_LEN];
                buf[..n].copy_from_slice(payload.data());
                let c = inject.counter(f, due) % p.modulo.max(1);
                p.counter.put_bits(&mut buf[..n], c);
                p.protection.seal(&mut buf[..n], c);
                frame = with_data(&payload, &buf[..n]);
                checksum_byte = p.protection.checksum_byte;
            }
            inject.damage(f, &mut frame, checksum_byte);
            send(&frame);
            self.sent[k] += 1;
        }
    }

    /// Frames sent so far, per message in the schedule's order.
    pub fn sent(&self) -> &[u64] {
        &self.sent
    }

    /// The most cyclic frames any tick sends (over the longest period plus its phase, at most
    /// one minute of ticks at 1 ms).
    pub fn busiest_tick(&self) -> usize {
        let horizon = self
            .cycle
            .iter()
            .map(|(p, s)| s + p)
            .max()
            .unwrap_or(0)
            .min(60_000);
        (0..horizon.max(1))
            .map(|t| {
                (0..self.cycle.len())
                    .filter(|&k| self.cyclic_due(k, t))
                    .count()
            })
            .max()
            .unwrap_or(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ford() -> Database {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/dbc/opendbc/ford_lincoln_base_pt.dbc"
        );
        Database::parse(&crate::can::dbc::decode_text(&std::fs::read(path).unwrap())).unwrap()
    }

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn every_node_but_the_ecu_s_sends_its_messages_on_their_cycles_spread_over_the_ticks() {
        let db = ford();
        let ecu = "PSCM";
        let spec = RestbusSpec {
            ecu_node: Some(ecu.into()),
            ..Default::default()
        };
        let s = Schedule::plan(&db, &spec, &[]).unwrap();
        assert!(!s.messages.is_empty());
        for p in &s.messages {
            let m = db.message(&p.name).unwrap();
            assert_ne!(m.transmitter(), Some(ecu), "{}", p.name);
            assert_ne!(m.send().kind, Some(SendKind::NotSent), "{}", p.name);
            if p.kind.is_cyclic() {
                assert_eq!(p.period, m.cycle_time(), "{}", p.name);
            }
        }
        // The phases spread each period's messages over its ticks: a tick sends at most
        // ceil(count / period) messages of each period, and perhaps each message with a start
        // delay of its own.
        let sender = Sender::new(&s, MS);
        let mut count: BTreeMap<u64, u64> = BTreeMap::new();
        for m in &s.messages {
            if let Some(p) = m.period {
                *count.entry(p.as_millis() as u64).or_default() += 1;
            }
        }
        let delayed = s
            .messages
            .iter()
            .filter(|m| m.start_delay.is_some())
            .count() as u64;
        let bound: u64 = count.iter().map(|(p, c)| c.div_ceil(*p)).sum::<u64>() + delayed;
        let busiest = sender.busiest_tick();
        println!(
            "{} messages, (period ms, count) {count:?}, busiest tick {busiest} frames, bound {bound}",
            s.messages.len()
        );
        assert!(busiest as u64 <= bound, "{busiest} > {bound}");
    }

    #[test]
    fn each_message_goes_out_at_its_period_and_an_event_one_once_at_the_start() {
        let db = ford();
        let s = Schedule::plan(
            &db,
            &RestbusSpec {
                ecu_node: Some("PSCM".into()),
                ..Default::default()
            },
            &[],
        )
        .unwrap();
        let mut sender = Sender::new(&s, MS);
        let mut frames = Vec::new();
        for tick in 0..10_000 {
            sender.send_due(tick, &OutputValues::default(), &mut |f| {
                frames.push((tick, *f))
            });
        }
        for (k, m) in s.messages.iter().enumerate() {
            let n = sender.sent()[k];
            match m.period {
                // 10 s of ticks: every period's count, give or take the one the phase cuts.
                Some(p) => {
                    let expected = 10_000 / p.as_millis() as u64;
                    assert!(
                        n.abs_diff(expected) <= 1,
                        "{}: {n} frames, {expected} expected",
                        m.name
                    );
                }
                None => assert_eq!(n, u64::from(m.repetitions), "{}", m.name),
            }
            // Every frame carries the template.
            assert!(
                frames
                    .iter()
                    .filter(|(_, f)| f.can_id() == m.id)
                    .all(|(_, f)| f.data() == m.data.as_slice()),
                "{}",
                m.name
            );
        }
    }

    #[test]
    fn names_the_profile_does_not_match_are_refused_by_key() {
        let db = ford();
        let bad = |spec: RestbusSpec| Schedule::plan(&db, &spec, &[]).unwrap_err().key;
        assert_eq!(
            bad(RestbusSpec {
                nodes: vec!["NOPE".into()],
                ..Default::default()
            }),
            "nodes"
        );
        assert_eq!(
            bad(RestbusSpec {
                exclude: vec!["NoSuchMessage".into()],
                ..Default::default()
            }),
            "exclude"
        );
        assert_eq!(
            bad(RestbusSpec {
                ecu_node: Some("PSCM".into()),
                messages: vec![db.messages()[0].name().into()],
                ..Default::default()
            }),
            "ecu_node"
        );
    }

    #[test]
    fn a_mapped_or_excluded_message_is_not_the_restbus_s() {
        let db = ford();
        let first = &db.messages()[0];
        let spec = RestbusSpec {
            ecu_node: Some("PSCM".into()),
            exclude: vec![db.messages()[1].name().into()],
            ..Default::default()
        };
        let s = Schedule::plan(&db, &spec, &[first.id()]).unwrap();
        assert!(!s.messages.iter().any(|m| m.name == first.name()));
        assert!(!s.messages.iter().any(|m| m.name == db.messages()[1].name()));
    }

    #[test]
    fn a_signal_goes_out_at_its_start_value_or_the_profile_s_by_number_or_name() {
        let db = ford();
        let (msg, sig) = ("IPMA_Data4", "VehVActlAdas_D_Qf");
        let layout = db.message(msg).unwrap().signal(sig).unwrap().layout();
        let plan = |values: &[(&str, toml::Value)]| {
            let spec = RestbusSpec {
                messages: vec![msg.into()],
                values: values
                    .iter()
                    .map(|(k, v)| ((*k).to_owned(), v.clone()))
                    .collect(),
                ..Default::default()
            };
            Schedule::plan(&db, &spec, &[])
        };
        let key = format!("{msg}.{sig}");
        // GenSigStartValue 1: "No_Data_Exists"; cantools reads the same raw_initial.
        let start = plan(&[]).unwrap();
        assert_eq!(layout.get_bits(&start.messages[0].data), 1);
        let named = plan(&[(&key, toml::Value::String("OK".into()))]).unwrap();
        assert_eq!(layout.get_bits(&named.messages[0].data), 3);
        let number = plan(&[(&key, toml::Value::Integer(2))]).unwrap();
        assert_eq!(layout.get_bits(&number.messages[0].data), 2);
        let e = plan(&[(&key, toml::Value::String("Bogus".into()))]).unwrap_err();
        assert!(
            e.reason.contains("is none of") && e.reason.contains("OK"),
            "{e}"
        );
        let e = plan(&[("IPMA_Data4.NoSuchSignal", toml::Value::Integer(0))]).unwrap_err();
        assert!(e.key.starts_with("values."), "{e}");
    }

    /// A small DBC: one cyclic message and one on-event message with a 30 ms minimum gap and
    /// two repetitions, both carrying the plant's speed.
    fn speed_db() -> Database {
        Database::parse(
            "VERSION \"\"\nBU_: ENG ECU\n\
             BO_ 256 Cyc: 8 ENG\n SG_ Speed : 0|16@1+ (0.01,0) [0|655.35] \"km/h\" ECU\n \
             SG_ Other : 16|8@1+ (1,0) [0|255] \"\" ECU\n\
             BO_ 257 Evt: 8 ENG\n SG_ SpeedE : 0|16@1+ (0.01,0) [0|655.35] \"km/h\" ECU\n\
             BA_DEF_ BO_ \"GenMsgCycleTime\" INT 0 65535;\n\
             BA_DEF_ BO_ \"GenMsgSendType\" ENUM \"Cyclic\",\"OnEvent\";\n\
             BA_DEF_ BO_ \"GenMsgDelayTime\" INT 0 65535;\n\
             BA_DEF_ BO_ \"GenMsgNrOfRepetition\" INT 0 255;\n\
             BA_DEF_ SG_ \"GenSigStartValue\" INT 0 65535;\n\
             BA_ \"GenMsgCycleTime\" BO_ 256 10;\n\
             BA_ \"GenMsgSendType\" BO_ 256 0;\n\
             BA_ \"GenMsgSendType\" BO_ 257 1;\n\
             BA_ \"GenMsgDelayTime\" BO_ 257 30;\n\
             BA_ \"GenMsgNrOfRepetition\" BO_ 257 2;\n\
             BA_ \"GenSigStartValue\" SG_ 256 Other 7;\n",
        )
        .unwrap()
    }

    fn speed_spec(values: &str) -> RestbusSpec {
        RestbusSpec {
            nodes: vec!["ENG".into()],
            values: toml::from_str(values).unwrap(),
            ..Default::default()
        }
    }

    #[test]
    fn a_signal_carries_a_plant_quantity_and_an_event_message_sends_when_it_changes() {
        let db = speed_db();
        let spec = speed_spec(
            "\"Cyc.Speed\" = { quantity = \"speed_kmh\", factor = 0.5, offset = 1.0 }\n\
             \"Evt.SpeedE\" = { quantity = \"speed_kmh\" }",
        );
        let s = Schedule::plan(&db, &spec, &[]).unwrap();
        let mut sender = Sender::new(&s, MS);
        let layout = |m: &str, sig: &str| db.message(m).unwrap().signal(sig).unwrap().layout();
        let (speed, other, speed_e) = (
            layout("Cyc", "Speed"),
            layout("Cyc", "Other"),
            layout("Evt", "SpeedE"),
        );
        let mut values = OutputValues::default();
        let mut sent: Vec<(u64, Frame)> = Vec::new();
        // 50 km/h for 100 ms, then 60 km/h from tick 100 (and a second change at tick 110,
        // inside the minimum gap), for 300 ms.
        for tick in 0..300u64 {
            let v = match tick {
                0..100 => 50.0,
                100..110 => 60.0,
                _ => 70.0,
            };
            values.set(Output::Speed, v);
            sender.send_due(tick, &values, &mut |f| sent.push((tick, *f)));
        }
        let cyc: Vec<&(u64, Frame)> = sent
            .iter()
            .filter(|(_, f)| f.can_id().raw() == 256)
            .collect();
        assert_eq!(cyc.len(), 30, "every 10 ms");
        for (tick, f) in &cyc {
            let v = if *tick < 100 {
                50.0
            } else if *tick < 110 {
                60.0
            } else {
                70.0
            };
            assert!(
                (speed.get(f.data()) - (0.5 * v + 1.0)).abs() < 0.006,
                "tick {tick}"
            );
            assert_eq!(other.get(f.data()), 7.0, "the start value stays");
        }
        let evt: Vec<(u64, f64)> = sent
            .iter()
            .filter(|(_, f)| f.can_id().raw() == 257)
            .map(|(t, f)| (*t, speed_e.get(f.data())))
            .collect();
        let ticks: Vec<u64> = evt.iter().map(|e| e.0).collect();
        // The start (50 km/h differs from the start value 0): at tick 0 and two repetitions
        // 30 ms apart. The change to 60 at tick 100 goes out at once (the last frame was at 60);
        // the change to 70 at tick 110 waits for the 30 ms gap (tick 130), then repeats twice.
        assert_eq!(ticks, [0, 30, 60, 100, 130, 160, 190], "{evt:?}");
        let values: Vec<f64> = evt.iter().map(|e| (e.1 * 100.0).round() / 100.0).collect();
        assert_eq!(values, [50.0, 50.0, 50.0, 60.0, 70.0, 70.0, 70.0]);
    }

    #[test]
    fn a_bad_quantity_value_names_its_key() {
        let db = speed_db();
        for (values, reason) in [
            (
                "\"Cyc.Speed\" = { quantity = \"warp\" }",
                "no plant output quantity",
            ),
            (
                "\"Cyc.Speed\" = { quantity = \"speed_kmh\", gain = 2 }",
                "unknown key `gain`",
            ),
            (
                "\"Cyc.Speed\" = { quantity = \"speed_kmh\", factor = 0 }",
                "factor",
            ),
            ("\"Cyc.Speed\" = { factor = 2 }", "needs `quantity"),
        ] {
            let e = Schedule::plan(&db, &speed_spec(values), &[]).unwrap_err();
            assert_eq!(e.key, "values.\"Cyc.Speed\"", "{values}");
            assert!(e.reason.contains(reason), "{values}: {}", e.reason);
        }
    }
}
