//! Receive supervision of the ECU's commands, the plant's one receive pass: every frame that
//! reaches the plant is either accepted, with what it carries in SI units ([`Commands`]) and its
//! counter, or rejected with a reason, counted by kind, and raised as a fault bit for the next
//! status frame ([`RxSupervisor::accept_arrived`]). Each checksum is computed once per frame.
//!
//! Pure: time comes in as `now_ns`, the frame's *arrival time* (any monotonic nanosecond clock;
//! the plant passes [`crate::can::transport::Received::arrival_ns`], the kernel's receive
//! timestamp on `CLOCK_MONOTONIC`, or the time it was read when there is none), and timeouts
//! are checked at the time of the step ([`RxSupervisor::check_timeouts`]), counting from the
//! step that applied the last valid frame ([`RxSupervisor::accept_arrived`]). Judging by arrival
//! time, not by the time the plant got round to reading, keeps the plant's own stalls out of
//! the verdicts: frames that arrived 1 ms apart are 1 ms apart however late they are read.
//! State is sized when the supervisor is built; after that no allocation and no panics on any
//! frame or any sequence of times (time going backwards included).
//!
//! Checks, in order, each ending the frame's journey when it fails:
//! 1. identifier: one of the profile's input messages, else `UnknownId`;
//! 2. rate: at most `flood_rate_factor` times the message's nominal rate by arrival time, with
//!    a burst allowance of `flood_burst` frames (a generic cell-rate algorithm: a backlog read
//!    at once after a plant stall arrived at the sender's rate and is not a flood, a sender at
//!    10x is one within a few ms), else `Flood`; the excess is dropped before any other work;
//! 3. length (and classic/FD format) as in the DBC, else `WrongDlc`;
//! 4. protected messages: the checksum of the message's E2E profile, else `BadChecksum`; then
//!    the counter must step by 1 up to the profile's `max_delta_counter` (AUTOSAR E2E's
//!    MaxDeltaCounter, default 1): a repeat is `CounterFrozen`, a larger step `CounterJump`. A
//!    step that looks continuous after an arrival gap longer than `modulo − 1` periods of the
//!    message (15 for a 4-bit counter: the counter has wrapped, e.g. 16 frames lost) is a
//!    `CounterJump` too, which closes the 16·k alias of a 4-bit counter. Either way the next
//!    frame is judged against the jumped-to value, so one loss costs one rejection (a gap
//!    longer than the timeout is a timeout and a resynchronisation instead, below);
//! 5. every mapped signal within its DBC `[min|max]`, and every code (run command, bar mode) a
//!    value the plant knows, else `OutOfRange`.
//!
//! Resynchronisation needs proof of life: at start and after a timeout, a protected message is
//! accepted again only once its counter advances, i.e. on the second of two consecutive frames
//! whose counters step by one. The first is held (not applied, counted as synchronising, no
//! fault); a frozen counter stays rejected as `CounterFrozen`, so a hung sender that repeats its
//! last frame keeps the timeout's fallback applied however long it lasts.

use super::faults::FaultBits;
use super::message_map::{DecodeError, MessageMap};
use super::profile::BusProfile;
use super::quantity::{Input, InputValues, Kind};
use crate::can::e2e::{self, CounterStep};
use crate::can::{CanId, Frame};

/// The kind of a rejection, for counting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RejectKind {
    /// Not an identifier the plant reads.
    UnknownId,
    /// Arrived faster than the flood limit.
    Flood,
    /// Wrong number of data bytes.
    WrongDlc,
    /// Checksum mismatch.
    BadChecksum,
    /// Counter stepped by more than one.
    CounterJump,
    /// Counter repeated.
    CounterFrozen,
    /// A value outside its DBC range.
    OutOfRange,
    /// The first frame at start or after a timeout, held until the next shows the counter
    /// advancing (not a fault, and not among [`RejectKind::ALL`]).
    Synchronising,
}

impl RejectKind {
    /// All kinds.
    pub const ALL: [Self; 7] = [
        Self::UnknownId,
        Self::Flood,
        Self::WrongDlc,
        Self::BadChecksum,
        Self::CounterJump,
        Self::CounterFrozen,
        Self::OutOfRange,
    ];

    /// The status fault bit this kind raises.
    pub fn fault(self) -> FaultBits {
        match self {
            Self::UnknownId => FaultBits::UNKNOWN_ID,
            Self::Flood => FaultBits::FLOOD,
            Self::WrongDlc => FaultBits::BAD_DLC,
            Self::BadChecksum => FaultBits::BAD_CHECKSUM,
            Self::CounterJump => FaultBits::COUNTER_JUMP,
            Self::CounterFrozen => FaultBits::COUNTER_FROZEN,
            Self::OutOfRange => FaultBits::OUT_OF_RANGE,
            Self::Synchronising => FaultBits::NONE,
        }
    }

    /// A short name for reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::UnknownId => "UnknownId",
            Self::Flood => "Flood",
            Self::WrongDlc => "WrongDlc",
            Self::BadChecksum => "BadChecksum",
            Self::CounterJump => "CounterJump",
            Self::CounterFrozen => "CounterFrozen",
            Self::OutOfRange => "OutOfRange",
            Self::Synchronising => "Synchronising",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// Why a frame was not accepted (plain data; format it off the loop thread). `message` is an
/// index into the profile's input messages.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Rejection {
    /// Not an identifier the plant reads.
    #[error("unknown CAN ID {id}")]
    UnknownId {
        /// The frame's identifier.
        id: CanId,
    },
    /// Arrived faster than the flood limit; dropped unread.
    #[error("input message #{message} flood: dropped")]
    Flood {
        /// Which message.
        message: usize,
    },
    /// Wrong number of data bytes.
    #[error("input message #{message} with {len} data bytes")]
    WrongDlc {
        /// Which message.
        message: usize,
        /// The frame's length.
        len: u8,
    },
    /// Checksum mismatch.
    #[error("input message #{message} checksum 0x{found:02X}, expected 0x{expected:02X}")]
    BadChecksum {
        /// Which message.
        message: usize,
        /// The checksum of the other bytes.
        expected: u8,
        /// The checksum byte.
        found: u8,
    },
    /// Counter stepped by more than one.
    #[error("input message #{message} counter jumped from {previous} to {counter}")]
    CounterJump {
        /// Which message.
        message: usize,
        /// The counter of the previous good frame.
        previous: u64,
        /// This frame's counter.
        counter: u64,
    },
    /// Counter repeated.
    #[error("input message #{message} counter frozen at {counter}")]
    CounterFrozen {
        /// Which message.
        message: usize,
        /// The repeated counter.
        counter: u64,
    },
    /// The first frame at start or after a timeout: held until the counter proves alive.
    #[error("input message #{message} counter {counter}: waiting for the next to advance")]
    Synchronising {
        /// Which message.
        message: usize,
        /// This frame's counter.
        counter: u64,
    },
    /// A value outside its DBC range, or a code the plant does not know.
    #[error("input message #{message} signal #{signal} = {value} out of range")]
    OutOfRange {
        /// Which message.
        message: usize,
        /// Index of the signal in its DBC message.
        signal: usize,
        /// Physical value in DBC units (or the decoded code).
        value: f64,
    },
}

impl Rejection {
    /// The index of the message rejected (`None` for an unknown identifier).
    pub fn message(&self) -> Option<usize> {
        match *self {
            Self::UnknownId { .. } => None,
            Self::Flood { message }
            | Self::WrongDlc { message, .. }
            | Self::BadChecksum { message, .. }
            | Self::CounterJump { message, .. }
            | Self::CounterFrozen { message, .. }
            | Self::Synchronising { message, .. }
            | Self::OutOfRange { message, .. } => Some(message),
        }
    }

    /// The kind, for counting.
    pub fn kind(&self) -> RejectKind {
        match self {
            Self::UnknownId { .. } => RejectKind::UnknownId,
            Self::Flood { .. } => RejectKind::Flood,
            Self::WrongDlc { .. } => RejectKind::WrongDlc,
            Self::BadChecksum { .. } => RejectKind::BadChecksum,
            Self::CounterJump { .. } => RejectKind::CounterJump,
            Self::CounterFrozen { .. } => RejectKind::CounterFrozen,
            Self::OutOfRange { .. } => RejectKind::OutOfRange,
            Self::Synchronising { .. } => RejectKind::Synchronising,
        }
    }
}

/// What an accepted command frame carries, in SI units; `None` where the frame carries no
/// value of the quantity (its message does not map it, or the signal is on another multiplexor
/// page).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Commands {
    /// Mean road-wheel angle, rad, positive to the left.
    pub road_wheel_angle: Option<f64>,
    /// Active-bar actuator torque command, front and rear, N m.
    pub bar_torque: [Option<f64>; 2],
    /// Longitudinal speed set-point, m/s.
    pub speed_setpoint: Option<f64>,
    /// Run command code (0 Pause, 1 Run, 2 Reset): a whole number within those.
    pub run_command: Option<f64>,
    /// Bar mode code (0 None, 1 Passive, 2 Active): a whole number within those.
    pub bar_mode: Option<f64>,
}

impl Commands {
    /// From decoded values in the quantities' edge units (NaN: not carried).
    fn from_edge(v: &InputValues) -> Self {
        let carried = |q: Input| Some(v.get(q)).filter(|x| !x.is_nan());
        Self {
            road_wheel_angle: carried(Input::RoadWheelAngle).map(f64::to_radians),
            bar_torque: [
                carried(Input::BarTorqueFront),
                carried(Input::BarTorqueRear),
            ],
            speed_setpoint: carried(Input::SpeedSetpoint).map(|kmh| kmh / 3.6),
            run_command: carried(Input::RunCommand),
            bar_mode: carried(Input::BarMode),
        }
    }
}

/// A frame the supervisor accepted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Accepted {
    /// Index of its message among the profile's input messages.
    pub message: usize,
    /// Its alive counter, if the message is protected.
    pub counter: Option<u64>,
    /// What it carries.
    pub commands: Commands,
}

/// Limits of the supervision.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RxConfig {
    /// A message may arrive at up to this many times its nominal rate (default 3).
    pub flood_rate_factor: u32,
    /// Frames a message may arrive back-to-back beyond that rate (default 30: a 30 ms loop
    /// stall on a 1 ms message still passes, as stalls of that size happen on a non-RT kernel).
    pub flood_burst: u32,
}

impl Default for RxConfig {
    fn default() -> Self {
        Self {
            flood_rate_factor: 3,
            flood_burst: 30,
        }
    }
}

/// Cumulative counts since start; per-message counts are indexed like the profile's inputs.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RxCounts {
    accepted: Vec<u64>,
    timeouts: Vec<u64>,
    rejected: [u64; 7],
    rejected_by_message: Vec<[u64; 7]>,
    synchronising: u64,
    error_frames: u64,
}

impl RxCounts {
    /// Frames of input message `message` accepted.
    pub fn accepted(&self, message: usize) -> u64 {
        self.accepted.get(message).copied().unwrap_or(0)
    }

    /// Frames rejected as `kind` (for [`RejectKind::Synchronising`], the frames held).
    pub fn rejected(&self, kind: RejectKind) -> u64 {
        match kind {
            RejectKind::Synchronising => self.synchronising,
            k => self.rejected[k.index()],
        }
    }

    /// Frames of message `message` rejected as `kind` (0 for [`RejectKind::Synchronising`]
    /// and [`RejectKind::UnknownId`], which are not counted per message).
    pub fn rejected_of(&self, message: usize, kind: RejectKind) -> u64 {
        match kind {
            RejectKind::Synchronising => 0,
            k => self
                .rejected_by_message
                .get(message)
                .map_or(0, |r| r[k.index()]),
        }
    }

    /// Frames held at start or after a timeout until their counter advanced.
    pub fn synchronising(&self) -> u64 {
        self.synchronising
    }

    /// All rejected frames.
    pub fn rejected_total(&self) -> u64 {
        self.rejected.iter().sum()
    }

    /// Error frames the transport reported.
    pub fn error_frames(&self) -> u64 {
        self.error_frames
    }

    /// Times input message `message` went from fresh to timed out.
    pub fn timeouts(&self, message: usize) -> u64 {
        self.timeouts.get(message).copied().unwrap_or(0)
    }
}

#[derive(Debug, Clone)]
struct Channel {
    map: MessageMap,
    /// An arrival gap longer than this with a counter step that looks continuous means the
    /// counter wrapped: `(modulo - 1)` periods (`None`: no period, or not protected).
    wrap_gap_ns: Option<u64>,
    /// Arrival time of the frame whose counter is `last_counter`.
    last_counter_ns: Option<u64>,
    emission_ns: u64,
    tolerance_ns: u64,
    /// Theoretical arrival time of the rate limiter.
    tat_ns: u64,
    /// No accepted frame for this long: timed out (`None`: not supervised).
    timeout_ns: Option<u64>,
    /// The quantities with a timeout: only a frame carrying one of them (on a multiplexed
    /// message, a frame of their page) keeps the message from timing out.
    supervised: Vec<usize>,
    last_counter: Option<u64>,
    last_accepted_ns: Option<u64>,
    required_since_ns: Option<u64>,
    timed_out: bool,
}

impl Channel {
    /// The channel of a command message: its timeout is the least of its quantities'.
    fn command(map: &MessageMap, profile: &BusProfile, config: &RxConfig) -> Self {
        let supervised: Vec<usize> = Input::ALL
            .iter()
            .filter(|q| map.carries(q.index()) && profile.input_timeout(**q).is_some())
            .map(|q| q.index())
            .collect();
        let timeout = supervised
            .iter()
            .filter_map(|&q| profile.input_timeout(Input::ALL[q]))
            .min();
        Self::new(map, timeout, supervised, config)
    }

    fn new(
        map: &MessageMap,
        timeout: Option<std::time::Duration>,
        supervised: Vec<usize>,
        config: &RxConfig,
    ) -> Self {
        let period_ns = u64::try_from(map.period().as_nanos()).unwrap_or(u64::MAX);
        let emission_ns = (period_ns / u64::from(config.flood_rate_factor.max(1))).max(1);
        let timeout_ns = timeout.map(|d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX));
        let wrap_gap_ns = map
            .protected()
            .filter(|_| period_ns > 0)
            .map(|p| period_ns.saturating_mul(p.modulo.saturating_sub(1).max(1)));
        Self {
            map: map.clone(),
            wrap_gap_ns,
            last_counter_ns: None,
            emission_ns,
            tolerance_ns: emission_ns.saturating_mul(u64::from(config.flood_burst)),
            tat_ns: 0,
            timeout_ns,
            supervised,
            last_counter: None,
            last_accepted_ns: None,
            required_since_ns: None,
            timed_out: false,
        }
    }

    /// Generic cell-rate algorithm (virtual scheduling): conforming frames push the theoretical
    /// arrival time on by one emission interval; a frame that would push it further than the
    /// tolerance ahead of now is dropped without moving it.
    fn conforms(&mut self, now_ns: u64) -> bool {
        let tat = self.tat_ns.max(now_ns);
        if tat - now_ns > self.tolerance_ns {
            return false;
        }
        self.tat_ns = tat.saturating_add(self.emission_ns);
        true
    }
}

/// What a supervisor's messages are, which decides the fault bits its verdicts raise.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Role {
    /// The commands the plant reads: each rejection raises its kind's bit, a required
    /// message's timeout CommandTimeout.
    Commands,
    /// The ECU's other messages (`[ecu]`): any rejection raises EcuMessageInvalid, a timeout
    /// EcuMessageMissing.
    EcuMessages,
}

/// Supervises the commands the plant receives (or the ECU's other messages,
/// [`RxSupervisor::ecu_messages`]). See the module doc for the checks.
#[derive(Debug, Clone)]
pub struct RxSupervisor {
    channels: Vec<Channel>,
    counts: RxCounts,
    window: FaultBits,
    role: Role,
}

impl RxSupervisor {
    /// A supervisor for the input messages of `profile`. By default no message is required:
    /// see [`set_required`](Self::set_required).
    pub fn new(profile: &BusProfile, config: RxConfig) -> Self {
        let channels: Vec<Channel> = profile
            .inputs()
            .iter()
            .map(|m| Channel::command(m, profile, &config))
            .collect();
        Self::of(channels, Role::Commands)
    }

    /// A supervisor for the ECU's own messages of `profile` (`[ecu]`,
    /// [`BusProfile::ecu`]), indexed like them: the same checks as the commands' but the value
    /// ranges (no signal of them is mapped), each message timed out after its own timeout; a
    /// rejection raises [`FaultBits::ECU_MESSAGE_INVALID`] and a required message that is
    /// missing [`FaultBits::ECU_MESSAGE_MISSING`]. The plant requires them all from the ECU's
    /// first frame ([`require_all`](Self::require_all)).
    pub fn ecu_messages(profile: &BusProfile, config: RxConfig) -> Self {
        let channels: Vec<Channel> = profile
            .ecu()
            .messages
            .iter()
            .map(|w| Channel::new(&w.map, w.timeout, Vec::new(), &config))
            .collect();
        Self::of(channels, Role::EcuMessages)
    }

    fn of(channels: Vec<Channel>, role: Role) -> Self {
        let n = channels.len();
        Self {
            channels,
            counts: RxCounts {
                accepted: vec![0; n],
                timeouts: vec![0; n],
                rejected_by_message: vec![[0; 7]; n],
                ..RxCounts::default()
            },
            window: FaultBits::NONE,
            role,
        }
    }

    /// Whether `id` is one of this supervisor's messages (no allocation: a scan of the
    /// profile's messages).
    pub fn knows(&self, id: CanId) -> bool {
        self.channels.iter().any(|c| c.map.id() == id)
    }

    /// Number of messages supervised.
    pub fn len(&self) -> usize {
        self.channels.len()
    }

    /// Whether no message is supervised.
    pub fn is_empty(&self) -> bool {
        self.channels.is_empty()
    }

    /// Marks every message required from `now_ns` on (see [`set_required`](Self::set_required));
    /// a message already required keeps its time.
    pub fn require_all(&mut self, now_ns: u64) {
        for k in 0..self.channels.len() {
            self.set_required(k, true, now_ns);
        }
    }

    /// Judges one received frame at `now_ns` (arrival and step alike): see
    /// [`accept_arrived`](Self::accept_arrived).
    pub fn accept(&mut self, frame: &Frame, now_ns: u64) -> Result<Accepted, Rejection> {
        self.accept_arrived(frame, now_ns, now_ns)
    }

    /// The receive pass: judges one frame that arrived at `arrival_ns` and is applied by the
    /// step at `step_ns` (the first step whose time is not before its arrival), counts the
    /// verdict, and on acceptance returns what the frame carries in SI units with its counter.
    /// Each checksum is computed once. Rate and counter are judged at the arrival time, and a
    /// timeout counts from the step that applied the last valid frame. That is the same within
    /// a step, and it is what a lockstep replay of the log (which records the step's time) can
    /// reproduce exactly.
    pub fn accept_arrived(
        &mut self,
        frame: &Frame,
        arrival_ns: u64,
        step_ns: u64,
    ) -> Result<Accepted, Rejection> {
        let result = self.judge(frame, arrival_ns, step_ns);
        match &result {
            Ok(a) => self.counts.accepted[a.message] += 1,
            Err(Rejection::Synchronising { .. }) => self.counts.synchronising += 1,
            Err(r) => {
                let kind = r.kind();
                self.counts.rejected[kind.index()] += 1;
                if let Some(per) = r
                    .message()
                    .and_then(|k| self.counts.rejected_by_message.get_mut(k))
                {
                    per[kind.index()] += 1;
                }
                self.window |= match self.role {
                    Role::Commands => kind.fault(),
                    Role::EcuMessages => FaultBits::ECU_MESSAGE_INVALID,
                };
            }
        }
        result
    }

    fn judge(&mut self, frame: &Frame, now_ns: u64, step_ns: u64) -> Result<Accepted, Rejection> {
        let id = frame.can_id();
        let Some(message) = self.channels.iter().position(|c| c.map.id() == id) else {
            return Err(Rejection::UnknownId { id });
        };
        let ch = &mut self.channels[message];
        if !ch.conforms(now_ns) {
            return Err(Rejection::Flood { message });
        }
        let counter = ch.map.check(frame).map_err(|e| match e {
            DecodeError::BadChecksum { expected, found } => Rejection::BadChecksum {
                message,
                expected,
                found,
            },
            _ => Rejection::WrongDlc {
                message,
                len: frame.len() as u8,
            },
        })?;
        if let (Some(counter), Some(p)) = (counter, ch.map.protected()) {
            let (Some(previous), Some(previous_ns)) = (ch.last_counter, ch.last_counter_ns) else {
                ch.last_counter = Some(counter);
                ch.last_counter_ns = Some(now_ns);
                return Err(Rejection::Synchronising { message, counter });
            };
            let gap_ns = now_ns.saturating_sub(previous_ns);
            let step = match e2e::counter_step(previous, counter, p.modulo) {
                CounterStep::Next => Some(1),
                CounterStep::Repeated => {
                    // The counter stood at this value now: the gap counts from here.
                    ch.last_counter_ns = Some(now_ns);
                    return Err(Rejection::CounterFrozen { message, counter });
                }
                CounterStep::Jumped { lost } => Some(lost + 1).filter(|&d| d <= p.max_delta),
            };
            ch.last_counter = Some(counter);
            ch.last_counter_ns = Some(now_ns);
            let wrapped = ch.wrap_gap_ns.is_some_and(|g| gap_ns > g);
            if step.is_none() || wrapped {
                return Err(Rejection::CounterJump {
                    message,
                    previous,
                    counter,
                });
            }
        }
        let mut values = InputValues::default();
        ch.map
            .decode_checked(frame, &mut values.0)
            .map_err(|e| match e {
                DecodeError::OutOfRange { signal, value } => Rejection::OutOfRange {
                    message,
                    signal,
                    value,
                },
                // Identifier, length and checksum were checked above.
                _ => Rejection::WrongDlc {
                    message,
                    len: frame.len() as u8,
                },
            })?;
        for b in &ch.map.bindings {
            let q = Input::ALL[b.quantity];
            let v = values.0[b.quantity];
            let (lo, hi) = q.range();
            if q.kind() == Kind::Code && !v.is_nan() && (v.fract() != 0.0 || v < lo || v > hi) {
                return Err(Rejection::OutOfRange {
                    message,
                    signal: b.signal,
                    value: v,
                });
            }
        }
        // A frame of another page of a multiplexed message carries none of the supervised
        // quantities: it is accepted, but it is no proof that they are fresh.
        if ch.supervised.is_empty() || ch.supervised.iter().any(|&q| !values.0[q].is_nan()) {
            ch.last_accepted_ns = Some(step_ns);
            ch.timed_out = false;
        }
        Ok(Accepted {
            message,
            counter,
            commands: Commands::from_edge(&values),
        })
    }

    /// Forgets every message's counter, as after a timeout: the next frame of each protected
    /// message is held until its successor steps on from it. For frames lost on the plant's
    /// side (a full receive queue), which are not the sender's counter jumps.
    pub fn resynchronise(&mut self) {
        for ch in &mut self.channels {
            ch.last_counter = None;
            ch.last_counter_ns = None;
        }
    }

    /// Counts error frames that the transport reported, and raises `ErrorFrame`.
    pub fn note_error_frames(&mut self, count: u64) {
        if count > 0 {
            self.counts.error_frames = self.counts.error_frames.saturating_add(count);
            self.window |= FaultBits::ERROR_FRAME;
        }
    }

    /// Marks whether the plant needs input message `message` now (for example the bar torques
    /// only while the bar mode is Active). A required message that is missing raises
    /// `CommandTimeout`, counting from the later of its last accepted frame and `now_ns`.
    pub fn set_required(&mut self, message: usize, required: bool, now_ns: u64) {
        let Some(ch) = self.channels.get_mut(message) else {
            return;
        };
        match (required, ch.required_since_ns) {
            (true, None) => ch.required_since_ns = Some(now_ns),
            (false, _) => ch.required_since_ns = None,
            (true, Some(_)) => {}
        }
    }

    /// Calls `timed_out(message)` for each supervised message with no accepted frame for its
    /// timeout (a message never received and not required is not timed out). Call once per
    /// tick: a timed-out required message raises `CommandTimeout` in every window it stays so,
    /// and a timed-out message's counter is forgotten so that its next frame resynchronises.
    pub fn check_timeouts(&mut self, now_ns: u64, mut timed_out: impl FnMut(usize)) {
        for (k, ch) in self.channels.iter_mut().enumerate() {
            let Some(limit) = ch.timeout_ns else {
                continue;
            };
            let reference = match (ch.last_accepted_ns, ch.required_since_ns) {
                (Some(a), Some(r)) => Some(a.max(r)),
                (a, r) => a.or(r),
            };
            let Some(reference) = reference else {
                continue;
            };
            if now_ns.saturating_sub(reference) <= limit {
                continue;
            }
            if !ch.timed_out {
                ch.timed_out = true;
                ch.last_counter = None;
                ch.last_counter_ns = None;
                self.counts.timeouts[k] += 1;
            }
            if ch.required_since_ns.is_some() {
                self.window |= match self.role {
                    Role::Commands => FaultBits::COMMAND_TIMEOUT,
                    Role::EcuMessages => FaultBits::ECU_MESSAGE_MISSING,
                };
            }
            timed_out(k);
        }
    }

    /// The fault bits raised since the previous call, for the next status frame; clears them.
    pub fn take_window_faults(&mut self) -> FaultBits {
        std::mem::take(&mut self.window)
    }

    /// Cumulative counts.
    pub fn counts(&self) -> &RxCounts {
        &self.counts
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn setup() -> (BusProfile, RxSupervisor) {
        let profile = BusProfile::embedded().unwrap();
        let sup = RxSupervisor::new(&profile, RxConfig::default());
        (profile, sup)
    }

    const STEER: usize = 0;
    const CTRL: usize = 2;

    fn steer(p: &BusProfile, deg: f64, counter: u64) -> Frame {
        let mut v = InputValues::default();
        v.set(Input::RoadWheelAngle, deg);
        p.inputs()[STEER].encode(&v.0, counter, 0)
    }

    fn accept(sup: &mut RxSupervisor, f: &Frame, t: u64) -> Result<usize, Rejection> {
        sup.accept(f, t).map(|a| a.message)
    }

    #[test]
    fn the_default_messages_are_in_id_order() {
        let (p, _) = setup();
        let names: Vec<&str> = p.inputs().iter().map(|m| m.name()).collect();
        assert_eq!(names, ["STEER_CMD", "ABAR_CMD", "PLANT_CTRL"]);
    }

    #[test]
    fn accepts_a_good_stream() {
        let (p, mut sup) = setup();
        for i in 0..100u64 {
            let r = sup.accept(&steer(&p, 5.0, i), i * MS);
            if i == 0 {
                // Held: the first frame proves nothing yet, and carries nothing.
                assert_eq!(r.unwrap_err().kind(), RejectKind::Synchronising);
                continue;
            }
            let a = r.unwrap();
            assert_eq!(a.message, STEER, "{i}");
            assert_eq!(a.counter, Some(i % 16));
            let deg = a.commands.road_wheel_angle.unwrap().to_degrees();
            assert!((deg - 5.0).abs() < 1e-9);
            assert_eq!(a.commands.bar_torque, [None; 2]);
        }
        assert_eq!(sup.counts().accepted(STEER), 99);
        assert_eq!(sup.counts().synchronising(), 1);
        assert_eq!(sup.counts().rejected_total(), 0);
        assert!(sup.take_window_faults().is_empty());
    }

    #[test]
    fn each_bad_input_is_rejected_counted_and_latched() {
        let (p, mut sup) = setup();
        let mut t = 0;
        let mut next = |sup: &mut RxSupervisor, f: &Frame| {
            t += MS;
            accept(sup, f, t)
        };
        assert_eq!(
            next(&mut sup, &steer(&p, 1.0, 15)).unwrap_err().kind(),
            RejectKind::Synchronising
        );
        assert!(next(&mut sup, &steer(&p, 1.0, 0)).is_ok());

        let unknown = Frame::new(0x7FF, &[1, 2]).unwrap();
        assert_eq!(
            next(&mut sup, &unknown),
            Err(Rejection::UnknownId {
                id: CanId::standard(0x7FF).unwrap()
            })
        );
        let short = Frame::new(0x100, &[0; 5]).unwrap();
        assert_eq!(
            next(&mut sup, &short).unwrap_err().kind(),
            RejectKind::WrongDlc
        );
        let mut bytes = [0u8; 8];
        bytes.copy_from_slice(steer(&p, 1.0, 1).data());
        bytes[7] ^= 0xFF;
        let corrupt = Frame::new(0x100, &bytes).unwrap();
        assert_eq!(
            next(&mut sup, &corrupt).unwrap_err().kind(),
            RejectKind::BadChecksum
        );
        assert!(next(&mut sup, &steer(&p, 1.0, 1)).is_ok());
        assert_eq!(
            next(&mut sup, &steer(&p, 1.0, 1)),
            Err(Rejection::CounterFrozen {
                message: STEER,
                counter: 1
            })
        );
        assert_eq!(
            next(&mut sup, &steer(&p, 1.0, 5)).unwrap_err().kind(),
            RejectKind::CounterJump
        );
        // Resynchronised on the jumped-to value.
        assert!(next(&mut sup, &steer(&p, 1.0, 6)).is_ok());
        match next(&mut sup, &steer(&p, 90.0, 7)) {
            Err(Rejection::OutOfRange { signal, value, .. }) => {
                assert_eq!(signal, 0);
                assert!((value - 90.0).abs() < 1e-6);
            }
            other => panic!("{other:?}"),
        }
        // A run command the plant does not know (3) is out of range though inside [0|15].
        let ctrl = Frame::new(0x102, &[0x03, 0, 0]).unwrap();
        assert_eq!(
            next(&mut sup, &ctrl).unwrap_err().kind(),
            RejectKind::OutOfRange
        );
        sup.note_error_frames(2);

        let c = sup.counts();
        for kind in [
            RejectKind::UnknownId,
            RejectKind::WrongDlc,
            RejectKind::BadChecksum,
            RejectKind::CounterFrozen,
            RejectKind::CounterJump,
        ] {
            assert_eq!(c.rejected(kind), 1, "{kind:?}");
        }
        assert_eq!(c.rejected(RejectKind::OutOfRange), 2);
        assert_eq!(c.rejected(RejectKind::Flood), 0);
        assert_eq!(c.error_frames(), 2);
        assert_eq!(c.accepted(STEER), 3);
        assert_eq!(c.synchronising(), 1);
        let faults = sup.take_window_faults();
        let expected = FaultBits::UNKNOWN_ID
            | FaultBits::BAD_DLC
            | FaultBits::BAD_CHECKSUM
            | FaultBits::COUNTER_FROZEN
            | FaultBits::COUNTER_JUMP
            | FaultBits::OUT_OF_RANGE
            | FaultBits::ERROR_FRAME;
        assert_eq!(faults, expected);
        assert!(sup.take_window_faults().is_empty(), "window not cleared");
    }

    #[test]
    fn an_accepted_frame_carries_its_commands_in_si_units_and_its_counter() {
        let (p, mut sup) = setup();
        let mut v = InputValues::default();
        v.set(Input::BarTorqueFront, 250.0);
        v.set(Input::BarTorqueRear, -12.5);
        let abar = |c: u64| p.inputs()[1].encode(&v.0, c, 0);
        let _ = sup.accept(&abar(6), 0);
        let a = sup.accept(&abar(7), 5 * MS).unwrap();
        assert_eq!((a.message, a.counter), (1, Some(7)));
        assert_eq!(
            a.commands,
            Commands {
                bar_torque: [Some(250.0), Some(-12.5)],
                ..Commands::default()
            }
        );
        // Run, passive bar, 100 km/h (README): unprotected, no counter; the speed in m/s.
        let ctrl = Frame::new(0x102, &[0x11, 0x10, 0x27]).unwrap();
        let a = sup.accept(&ctrl, 10 * MS).unwrap();
        assert_eq!((a.message, a.counter), (CTRL, None));
        assert_eq!(
            a.commands,
            Commands {
                speed_setpoint: Some(100.0 / 3.6),
                run_command: Some(1.0),
                bar_mode: Some(1.0),
                ..Commands::default()
            }
        );
        let _ = sup.accept(&steer(&p, -12.5, 3), 10 * MS);
        let a = sup.accept(&steer(&p, -12.5, 4), 11 * MS).unwrap();
        assert_eq!(a.commands.road_wheel_angle, Some((-12.5f64).to_radians()));
    }

    #[test]
    fn each_checksum_is_computed_once_per_received_frame() {
        let (p, mut sup) = setup();
        let mut bad = [0u8; 8];
        bad.copy_from_slice(steer(&p, 1.0, 3).data());
        bad[7] ^= 0xFF;
        let mut abar = InputValues::default();
        abar.set(Input::BarTorqueFront, 100.0);
        abar.set(Input::BarTorqueRear, -100.0);
        let abar = |c: u64| p.inputs()[1].encode(&abar.0, c, 0);
        // (frame, arrival, its verdict, the checksums its judgement may compute)
        let frames = [
            (steer(&p, 1.0, 0), 0, Err(RejectKind::Synchronising), 1),
            (steer(&p, 1.0, 1), MS, Ok(STEER), 1),
            (steer(&p, 90.0, 2), 2 * MS, Err(RejectKind::OutOfRange), 1),
            (
                Frame::new(0x100, &bad).unwrap(),
                3 * MS,
                Err(RejectKind::BadChecksum),
                1,
            ),
            (steer(&p, 1.0, 2), 3 * MS, Err(RejectKind::CounterFrozen), 1),
            (steer(&p, 1.0, 9), 4 * MS, Err(RejectKind::CounterJump), 1),
            (steer(&p, -2.0, 10), 5 * MS, Ok(STEER), 1),
            (abar(0), 5 * MS, Err(RejectKind::Synchronising), 1),
            (abar(1), 10 * MS, Ok(1), 1),
            (
                Frame::new(0x102, &[0x11, 0x10, 0x27]).unwrap(),
                10 * MS,
                Ok(CTRL),
                0,
            ),
            (
                Frame::new(0x100, &[0; 5]).unwrap(),
                11 * MS,
                Err(RejectKind::WrongDlc),
                0,
            ),
            (
                Frame::new(0x7FF, &[1]).unwrap(),
                11 * MS,
                Err(RejectKind::UnknownId),
                0,
            ),
        ];
        for (k, (frame, t, verdict, checksums)) in frames.iter().enumerate() {
            let before = e2e::checksums_computed();
            let r = accept(&mut sup, frame, *t).map_err(|r| r.kind());
            let computed = e2e::checksums_computed() - before;
            assert_eq!(&r, verdict, "frame {k}: {frame}");
            assert_eq!(computed, *checksums, "frame {k}: {frame} ({r:?})");
        }
        // A flood is dropped before any checksum.
        let frame = steer(&p, 1.0, 11);
        let before = e2e::checksums_computed();
        for _ in 0..100 {
            let _ = accept(&mut sup, &frame, 20 * MS);
        }
        let flooded = sup.counts().rejected(RejectKind::Flood);
        assert!(flooded > 50, "{flooded}");
        assert_eq!(e2e::checksums_computed() - before, 100 - flooded);
    }

    #[test]
    fn a_flood_at_ten_times_is_detected_and_trimmed_to_the_limit() {
        let (p, mut sup) = setup();
        // 1 s of STEER_CMD every 100 us (10 kHz, nominal 1 kHz); the same frame each time,
        // as a babbling sender would send it.
        let frame = steer(&p, 1.0, 0);
        let mut flood_at = None;
        let mut passed = 0u64;
        for i in 0..10_000u64 {
            let now = i * 100_000;
            match accept(&mut sup, &frame, now) {
                Err(Rejection::Flood { .. }) => {
                    flood_at.get_or_insert(now);
                }
                _ => passed += 1,
            }
        }
        let flood_at = flood_at.expect("flood not detected");
        assert!(
            flood_at < 10 * MS,
            "flood detected only after {flood_at} ns"
        );
        // What passes the rate limiter: 3x the nominal rate plus the burst.
        assert!((3000..=3035).contains(&passed), "{passed}");
        assert_eq!(sup.counts().rejected(RejectKind::Flood), 10_000 - passed);
        assert!(sup.take_window_faults().contains(FaultBits::FLOOD));
    }

    #[test]
    fn a_stalled_reader_is_not_a_flood() {
        let (p, mut sup) = setup();
        // 30 queued frames read in one go, at the same instant, after a 30 ms stall.
        for i in 0..30 {
            let r = accept(&mut sup, &steer(&p, 0.0, i), 30 * MS);
            assert!(r.is_ok() || i == 0, "{i}: {r:?}");
        }
    }

    #[test]
    fn timeouts_only_for_supervised_required_messages_and_resync_after() {
        let (p, mut sup) = setup();
        let timed_out = |sup: &mut RxSupervisor, t: u64| {
            let mut v = Vec::new();
            sup.check_timeouts(t, |k| v.push(k));
            v
        };
        assert!(timed_out(&mut sup, 1_000 * MS).is_empty());
        sup.set_required(STEER, true, 1_000 * MS);
        assert!(timed_out(&mut sup, 1_050 * MS).is_empty());
        assert_eq!(timed_out(&mut sup, 1_051 * MS), [STEER]);
        assert!(
            sup.take_window_faults()
                .contains(FaultBits::COMMAND_TIMEOUT)
        );

        assert!(
            accept(&mut sup, &steer(&p, 0.0, 2), 1_052 * MS).is_err(),
            "held"
        );
        assert!(accept(&mut sup, &steer(&p, 0.0, 3), 1_052 * MS).is_ok());
        assert!(timed_out(&mut sup, 1_053 * MS).is_empty());
        // 51 ms of silence, then a frame with an unrelated counter: held, and accepted once the
        // next one steps on from it.
        assert_eq!(timed_out(&mut sup, 1_104 * MS), [STEER]);
        assert!(accept(&mut sup, &steer(&p, 0.0, 12), 1_105 * MS).is_err());
        assert!(accept(&mut sup, &steer(&p, 0.0, 13), 1_106 * MS).is_ok());
        assert_eq!(sup.counts().timeouts(STEER), 2);

        // PLANT_CTRL has no timeout in the default profile: never reported.
        let ctrl = Frame::new(0x102, &[0x11, 0x10, 0x27]).unwrap();
        assert!(accept(&mut sup, &ctrl, 2_000 * MS).is_ok());
        sup.set_required(STEER, false, 2_000 * MS);
        sup.take_window_faults();
        let late = timed_out(&mut sup, 9_000 * MS);
        assert!(!late.contains(&CTRL), "{late:?}");
        assert!(sup.take_window_faults().is_empty());
    }

    #[test]
    fn a_frozen_counter_never_resynchronises() {
        let (p, mut sup) = setup();
        sup.set_required(STEER, true, 0);
        let _ = accept(&mut sup, &steer(&p, 4.0, 6), 0);
        assert!(accept(&mut sup, &steer(&p, 4.0, 7), MS).is_ok());
        // The sender hangs and repeats its last frame for 1 s: every frame is rejected, the
        // message stays timed out from 51 ms on, and no timeout lets the stale frame back in.
        let mut timed_out_ticks = 0;
        for k in 2..1_002u64 {
            let r = accept(&mut sup, &steer(&p, 4.0, 7), k * MS);
            assert!(r.is_err(), "tick {k}: {r:?}");
            let mut out = false;
            sup.check_timeouts(k * MS, |_| out = true);
            timed_out_ticks += u64::from(out);
        }
        assert_eq!(timed_out_ticks, 1_000 - 50);
        assert_eq!(sup.counts().accepted(STEER), 1);
        assert_eq!(sup.counts().timeouts(STEER), 1);
        let c = sup.counts();
        assert_eq!(
            c.rejected(RejectKind::CounterFrozen) + c.synchronising(),
            1_000 + 1
        );
        // Proof of life: two frames that step on.
        assert!(accept(&mut sup, &steer(&p, 4.0, 8), 1_002 * MS).is_ok());
    }

    #[test]
    fn a_backlog_after_a_plant_stall_is_judged_by_arrival_and_is_not_a_flood() {
        let (p, mut sup) = setup();
        sup.set_required(STEER, true, 0);
        // 100 frames that arrived 1 ms apart while the plant was stopped, all read at 100 ms
        // but judged at their arrival times: every one but the first (held) is accepted.
        for i in 0..100u64 {
            let r = accept(&mut sup, &steer(&p, 1.0, i), i * MS);
            assert!(r.is_ok() || i == 0, "{i}: {r:?}");
        }
        let mut out = false;
        sup.check_timeouts(100 * MS, |_| out = true);
        assert!(!out, "timed out");
        assert_eq!(sup.counts().rejected_total(), 0);
        assert!(sup.take_window_faults().is_empty());
        // The same backlog stamped with one read time (what the plant did before it used arrival
        // times) floods: the check above is what tells them apart.
        let (p, mut sup) = setup();
        for i in 0..100u64 {
            let _ = accept(&mut sup, &steer(&p, 1.0, i), 100 * MS);
        }
        assert!(sup.counts().rejected(RejectKind::Flood) > 50);
    }

    #[test]
    fn sixteen_lost_frames_with_a_continuous_looking_counter_are_a_counter_jump() {
        let (p, mut sup) = setup();
        let _ = accept(&mut sup, &steer(&p, 0.0, 0), 0);
        assert!(accept(&mut sup, &steer(&p, 0.0, 1), MS).is_ok());
        // Frames 2..=17 lost (16 of them): frame 18 carries counter 2, one step on from 1 in
        // 4 bits, and arrives 17 ms after frame 1.
        assert_eq!(
            accept(&mut sup, &steer(&p, 0.0, 18), 18 * MS),
            Err(Rejection::CounterJump {
                message: STEER,
                previous: 1,
                counter: 2
            })
        );
        // Judged against the jumped-to value: the next frame is accepted.
        assert!(accept(&mut sup, &steer(&p, 0.0, 19), 19 * MS).is_ok());
        // A 16 ms gap is beyond 15 periods too; a 15 ms gap with a step of one is not (the
        // sender paused without losing a frame, as far as a 4-bit counter can tell).
        assert_eq!(
            accept(&mut sup, &steer(&p, 0.0, 20), 35 * MS)
                .unwrap_err()
                .kind(),
            RejectKind::CounterJump
        );
        assert!(accept(&mut sup, &steer(&p, 0.0, 21), 50 * MS).is_ok());
        assert_eq!(sup.counts().rejected(RejectKind::CounterJump), 2);
        assert_eq!(sup.counts().accepted(STEER), 3);
    }

    #[test]
    fn max_delta_counter_two_accepts_a_step_of_two_and_no_more() {
        let profile_with = |delta: u64| {
            let text = super::super::profile::DEFAULT_PROFILE.replace(
                "[e2e.\"STEER_CMD\"]\n",
                &format!("[e2e.\"STEER_CMD\"]\nmax_delta_counter = {delta}\n"),
            );
            BusProfile::from_parts("test.toml", &text, "dbc", crate::can::dbc::EMBEDDED_DBC)
                .unwrap()
        };
        let p = profile_with(2);
        assert_eq!(p.inputs()[STEER].protected().unwrap().max_delta, 2);
        let mut sup = RxSupervisor::new(&p, RxConfig::default());
        let _ = accept(&mut sup, &steer(&p, 0.0, 0), 0);
        assert!(accept(&mut sup, &steer(&p, 0.0, 1), MS).is_ok());
        // One lost frame: a step of 2, accepted.
        assert_eq!(accept(&mut sup, &steer(&p, 0.0, 3), 3 * MS), Ok(STEER));
        // Two lost: a step of 3, a jump.
        assert_eq!(
            accept(&mut sup, &steer(&p, 0.0, 6), 6 * MS)
                .unwrap_err()
                .kind(),
            RejectKind::CounterJump
        );
        // Across the wrap: 15 -> 1 is a step of 2.
        assert!(accept(&mut sup, &steer(&p, 0.0, 15), 15 * MS).is_err());
        assert!(accept(&mut sup, &steer(&p, 0.0, 17), 17 * MS).is_ok());
        // The default (1) rejects the step of 2.
        let p = profile_with(1);
        let mut sup = RxSupervisor::new(&p, RxConfig::default());
        let _ = accept(&mut sup, &steer(&p, 0.0, 0), 0);
        assert!(accept(&mut sup, &steer(&p, 0.0, 1), MS).is_ok());
        assert_eq!(
            accept(&mut sup, &steer(&p, 0.0, 3), 3 * MS)
                .unwrap_err()
                .kind(),
            RejectKind::CounterJump
        );
    }

    #[test]
    fn time_going_backwards_does_not_panic() {
        let (p, mut sup) = setup();
        let _ = accept(&mut sup, &steer(&p, 0.0, 15), 10 * MS);
        assert!(accept(&mut sup, &steer(&p, 0.0, 0), 10 * MS).is_ok());
        // Far enough back to look like a burst: dropped as a flood, which is fine.
        let _ = accept(&mut sup, &steer(&p, 0.0, 1), 0);
        sup.check_timeouts(0, |_| {});
        let _ = accept(&mut sup, &steer(&p, 0.0, 2), u64::MAX);
        sup.check_timeouts(u64::MAX, |_| {});
        // Arrival times that go back and forth around the counter-gap limit.
        for (i, t) in [0, 40 * MS, 3 * MS, u64::MAX - 1, 1, 17 * MS, 0]
            .iter()
            .enumerate()
        {
            let _ = accept(&mut sup, &steer(&p, 0.0, 3 + i as u64), *t);
            sup.check_timeouts(t / 2, |_| {});
        }
    }

    /// A DBC whose node E sends CMD (read by the plant) and STATUS (20 ms, counter and
    /// CRC-8, no signal read) and DIAG (on event), with `[ecu] node = "E"`.
    fn ecu_profile() -> BusProfile {
        let dbc = "VERSION \"\"\nNS_ :\nBS_:\nBU_: E P\n\
            BO_ 256 CMD: 8 E\n SG_ Angle : 0|16@1- (0.01,0) [-40|40] \"deg\" P\n\n\
            BO_ 272 STATUS: 8 E\n SG_ State : 0|8@1+ (1,0) [0|255] \"\" P\n \
            SG_ Counter : 48|4@1+ (1,0) [0|15] \"\" P\n SG_ Crc : 56|8@1+ (1,0) [0|255] \"\" P\n\n\
            BO_ 273 DIAG: 8 E\n SG_ Byte : 0|8@1+ (1,0) [0|255] \"\" P\n\n\
            BA_DEF_ BO_ \"GenMsgCycleTime\" INT 0 10000;\n\
            BA_DEF_ BO_ \"GenMsgSendType\" ENUM \"Cyclic\",\"Event\";\n\
            BA_DEF_DEF_ \"GenMsgCycleTime\" 0;\nBA_DEF_DEF_ \"GenMsgSendType\" \"Cyclic\";\n\
            BA_ \"GenMsgCycleTime\" BO_ 256 10;\nBA_ \"GenMsgCycleTime\" BO_ 272 20;\n\
            BA_ \"GenMsgSendType\" BO_ 273 1;\n";
        let toml = "dbc = \"x.dbc\"\n[inputs.road_wheel_angle_deg]\nsignal = \"CMD.Angle\"\n\
            timeout_s = 0.05\n[ecu]\nnode = \"E\"\n\
            [e2e.STATUS]\nprofile = \"crc8_sae_j1850\"\ncounter = \"Counter\"\nchecksum = \"Crc\"\n";
        BusProfile::from_parts("p.toml", toml, "x.dbc", dbc).unwrap()
    }

    /// STATUS with counter `c`, sealed as the ECU seals it.
    fn status(p: &BusProfile, c: u64) -> Frame {
        p.ecu().messages[0].map.encode(&[], c, 0)
    }

    #[test]
    fn the_ecu_node_s_unmapped_messages_are_supervised_with_timeouts_from_their_periods() {
        let p = ecu_profile();
        let names: Vec<&str> = p.ecu().messages.iter().map(|w| w.map.name()).collect();
        // CMD is a command (supervised as one), not among the ECU's other messages.
        assert_eq!(names, ["STATUS", "DIAG"]);
        // Five periods of 20 ms; an event message has none.
        assert_eq!(
            p.ecu().messages[0].timeout,
            Some(std::time::Duration::from_millis(100))
        );
        assert_eq!(p.ecu().messages[1].timeout, None);
        let sup = RxSupervisor::ecu_messages(&p, RxConfig::default());
        assert!(sup.knows(CanId::standard(272).unwrap()));
        assert!(!sup.knows(CanId::standard(256).unwrap()));
    }

    #[test]
    fn an_ecu_message_that_stops_is_missing_after_its_timeout_and_not_before() {
        let p = ecu_profile();
        let mut sup = RxSupervisor::ecu_messages(&p, RxConfig::default());
        sup.require_all(0);
        let missing = |sup: &mut RxSupervisor, t: u64| {
            let mut v = Vec::new();
            sup.check_timeouts(t, |k| v.push(k));
            v
        };
        // Every 20 ms up to 1 s, then silence.
        for k in 0..=50u64 {
            let r = sup.accept(&status(&p, k), k * 20 * MS);
            assert!(r.is_ok() || k == 0, "{k}: {r:?}");
            assert!(missing(&mut sup, k * 20 * MS).is_empty(), "{k}");
        }
        sup.take_window_faults();
        let last = 1_000 * MS;
        for t in (last..=last + 100 * MS).step_by(MS as usize) {
            assert!(missing(&mut sup, t).is_empty(), "missing at {} ms", t / MS);
        }
        assert!(sup.take_window_faults().is_empty());
        assert_eq!(missing(&mut sup, last + 101 * MS), [0]);
        assert_eq!(sup.counts().timeouts(0), 1);
        assert_eq!(sup.counts().accepted(0), 50);
        // Its own bit, not the commands' CommandTimeout.
        assert_eq!(sup.take_window_faults(), FaultBits::ECU_MESSAGE_MISSING);
        // The event message DIAG never times out.
        assert_eq!(sup.counts().timeouts(1), 0);
        // Back: held, then accepted, and fresh again.
        assert!(sup.accept(&status(&p, 3), last + 200 * MS).is_err());
        assert!(sup.accept(&status(&p, 4), last + 220 * MS).is_ok());
        assert!(missing(&mut sup, last + 230 * MS).is_empty());
    }

    #[test]
    fn a_message_the_ecu_never_sends_is_missing_once_the_ecu_is_alive() {
        let p = ecu_profile();
        let mut sup = RxSupervisor::ecu_messages(&p, RxConfig::default());
        let mut out = false;
        // Not required yet: the ECU has not said a word.
        sup.check_timeouts(10_000 * MS, |_| out = true);
        assert!(!out);
        sup.require_all(10_000 * MS);
        sup.check_timeouts(10_100 * MS, |_| out = true);
        assert!(!out, "missing before its timeout");
        sup.check_timeouts(10_101 * MS, |_| out = true);
        assert!(out);
        assert_eq!(sup.counts().timeouts(0), 1);
    }

    #[test]
    fn a_counter_jump_and_a_bad_checksum_on_an_unmapped_ecu_message_are_counted_by_kind() {
        let p = ecu_profile();
        let mut sup = RxSupervisor::ecu_messages(&p, RxConfig::default());
        let mut t = 0;
        let mut at = |sup: &mut RxSupervisor, f: &Frame| {
            t += 20 * MS;
            sup.accept(f, t).map(|a| a.message).map_err(|r| r.kind())
        };
        assert_eq!(at(&mut sup, &status(&p, 0)), Err(RejectKind::Synchronising));
        assert_eq!(at(&mut sup, &status(&p, 1)), Ok(0));
        assert_eq!(at(&mut sup, &status(&p, 5)), Err(RejectKind::CounterJump));
        assert_eq!(at(&mut sup, &status(&p, 6)), Ok(0));
        let mut bad = [0u8; 8];
        bad.copy_from_slice(status(&p, 7).data());
        bad[7] ^= 0x5A;
        let bad = Frame::new(272, &bad).unwrap();
        assert_eq!(at(&mut sup, &bad), Err(RejectKind::BadChecksum));
        assert_eq!(at(&mut sup, &status(&p, 7)), Ok(0));
        assert_eq!(at(&mut sup, &status(&p, 7)), Err(RejectKind::CounterFrozen));
        let short = Frame::new(273, &[1, 2]).unwrap();
        assert_eq!(at(&mut sup, &short), Err(RejectKind::WrongDlc));
        let c = sup.counts();
        assert_eq!(c.rejected_of(0, RejectKind::CounterJump), 1);
        assert_eq!(c.rejected_of(0, RejectKind::BadChecksum), 1);
        assert_eq!(c.rejected_of(0, RejectKind::CounterFrozen), 1);
        assert_eq!(c.rejected_of(0, RejectKind::WrongDlc), 0);
        assert_eq!(c.rejected_of(1, RejectKind::WrongDlc), 1);
        assert_eq!(c.accepted(0), 3);
        assert_eq!(c.rejected_total(), 4);
        // One bit for them all, none of the commands' bits.
        assert_eq!(sup.take_window_faults(), FaultBits::ECU_MESSAGE_INVALID);
    }
}
