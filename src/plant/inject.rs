//! Fault injection: faults scheduled in model time that the plant applies to what it reads from
//! the driver, what its actuators deliver and what it publishes. Deterministic: a window is a
//! range of model steps, and noise comes from a seeded generator, so the same schedule on the
//! same inputs gives the same frames bit for bit. While any fault is active the plant raises
//! InjectedFault (PLANT_HEALTH), so every log shows it.
//!
//! Sensor faults change only what the bus carries (the model runs on); actuator faults change
//! the bar torque the model receives; a lost steering input makes the plant ignore the driver's
//! steering frames, so the command timeout and its fallback take over as for a real loss.

use rand::SeedableRng;
use rand::rngs::SmallRng;
use rand_distr::{Distribution, Normal};

use crate::bus::quantity::{Output, OutputValues};
use crate::can::Frame;
use crate::model::RK4_STABLE_REAL;

/// What a sensor fault does to one output quantity (in its bus unit: deg, N, km/h...).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SignalFault {
    /// Adds this value.
    Bias(f64),
    /// Multiplies by this factor.
    Scale(f64),
    /// Reads this value.
    Stuck(f64),
    /// Adds gaussian noise of this standard deviation.
    Noise(f64),
}

/// What a counter fault does on a protected output.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CounterFault {
    /// The counter repeats its value from the fault's start.
    Frozen,
    /// The counter steps by this many extra values each frame.
    Jump(u64),
}

/// What a checksum fault writes into a protected message's checksum byte (CANoe's checksum
/// disturbances), after the frame is sealed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChecksumFault {
    /// This value.
    Value(u8),
    /// The checksum of the fault's first frame, held.
    Freeze,
    /// A value drawn from the case's seeded generator, never the right one.
    Random,
    /// The right checksum plus this (modulo 256).
    Offset(u8),
}

/// What an actuator fault does to the bar torque the model receives (both axles).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TorqueFault {
    /// Stays at the torque commanded when the fault began.
    Stuck,
    /// Limited to +-this torque, N m.
    Limit(f64),
    /// The sign is reversed.
    Reversed,
    /// The actuators' first-order lag has this time constant, s, instead of the vehicle's
    /// `active_bar.time_constant_s` (a slow or worn actuator).
    Lag(f64),
}

/// One fault. A message is named by its index among the messages the plant sends
/// ([`crate::bus::BusProfile::sent_message`]): the profile's outputs, then its restbus's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fault {
    /// An output message (index into the profile's outputs) is not sent.
    Drop(usize),
    /// An output message repeats the values of the fault's start; its counter runs on (`false`)
    /// or repeats too (`true`).
    Freeze(usize, bool),
    /// An output quantity is corrupted on the bus.
    Signal(Output, SignalFault),
    /// The outputs go out this many model steps late (every message, values of an older tick).
    Latency(u64),
    /// A protected output message carries a wrong checksum.
    WrongChecksum(usize),
    /// A protected output message's counter misbehaves.
    Counter(usize, CounterFault),
    /// A protected message's checksum byte is replaced, in its first `count` frames of the
    /// window (0: every frame).
    Checksum(usize, ChecksumFault, u8),
    /// A cyclic message goes out every `factor` times its period (from its last frame).
    PeriodScale(usize, f64),
    /// The bar actuators misbehave.
    Torque(TorqueFault),
    /// No plant frame at all.
    BusOff,
    /// The plant ignores the driver's steering frames.
    SteeringLost,
}

/// A fault and its window of model steps `[from, to)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scheduled {
    /// The fault.
    pub fault: Fault,
    /// First model step it is active in.
    pub from_step: u64,
    /// First model step after it.
    pub to_step: u64,
}

/// Most model steps of injected latency (the history is preallocated).
pub const MAX_LATENCY_STEPS: u64 = 500;

/// Longest actuator time constant a lag fault may set, s.
pub const MAX_LAG_S: f64 = 10.0;

/// Slots for faults set over the bus (FAULT_CTRL), each holding one fault.
pub const REMOTE_SLOTS: usize = 8;

macro_rules! fault_kinds {
    ($($(#[$doc:meta])* $var:ident = $code:literal, $name:literal, $target:ident;)*) => {
        /// The kinds of fault: by name in suite files, by code in FAULT_CTRL's `Kind` (code 0
        /// there clears a slot).
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        pub enum FaultKind { $($(#[$doc])* $var = $code,)* }

        impl FaultKind {
            /// Every kind, in code order.
            pub const ALL: &'static [Self] = &[$(Self::$var,)*];

            /// Its name in suite files.
            pub fn name(self) -> &'static str {
                match self { $(Self::$var => $name,)* }
            }

            /// What it acts on.
            pub fn target(self) -> TargetKind {
                match self { $(Self::$var => TargetKind::$target,)* }
            }
        }
    };
}

fault_kinds! {
    /// An output message is not sent.
    Drop = 1, "drop", Message;
    /// An output message repeats its values; its counter runs on.
    Freeze = 2, "freeze", Message;
    /// An output message repeats its values and its counter.
    FreezeCounter = 3, "freeze_counter", Message;
    /// An output quantity reads `value` more (its bus unit).
    Bias = 4, "bias", Signal;
    /// An output quantity is multiplied by `value`.
    Scale = 5, "scale", Signal;
    /// An output quantity reads `value`.
    Stuck = 6, "stuck", Signal;
    /// An output quantity gets gaussian noise of sigma `value`.
    Noise = 7, "noise", Signal;
    /// Every output goes out `value` ms late.
    Latency = 8, "latency", Nothing;
    /// A protected output message has a wrong checksum.
    WrongChecksum = 9, "wrong_checksum", ProtectedMessage;
    /// A protected output message repeats its counter.
    CounterFrozen = 10, "counter_frozen", ProtectedMessage;
    /// A protected output message's counter steps `value` extra each frame.
    CounterJump = 11, "counter_jump", ProtectedMessage;
    /// The bar torque stays at the command of the fault's start.
    TorqueStuck = 12, "torque_stuck", Nothing;
    /// The bar torque is limited to +-`value` N m.
    TorqueLimit = 13, "torque_limit", Nothing;
    /// The bar torque's sign is reversed.
    TorqueReversed = 14, "torque_reversed", Nothing;
    /// The bar actuators' lag has the time constant `value` s.
    TorqueLag = 15, "torque_lag", Nothing;
    /// No plant frame at all.
    BusOff = 16, "bus_off", Nothing;
    /// The plant ignores the steering frames.
    SteeringLost = 17, "steering_lost", Nothing;
    /// A cyclic message goes out every `value` times its period (0.1 to 100).
    PeriodScale = 18, "period_scale", Message;
    /// A protected message's checksum byte reads `value` (0 to 255).
    ChecksumValue = 19, "checksum_value", ProtectedMessage;
    /// A protected message's checksum byte holds the value of the window's first frame.
    ChecksumFreeze = 20, "checksum_freeze", ProtectedMessage;
    /// A protected message's checksum byte is random (seeded; never the right value).
    ChecksumRandom = 21, "checksum_random", ProtectedMessage;
    /// A protected message's checksum byte is the right one plus `value` (1 to 255).
    ChecksumOffset = 22, "checksum_offset", ProtectedMessage;
}

/// What a kind of fault acts on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TargetKind {
    /// A message the plant sends (an output or a restbus message).
    Message,
    /// A message the plant sends with a counter and checksum.
    ProtectedMessage,
    /// An output quantity.
    Signal,
    /// The plant as a whole.
    Nothing,
}

/// What a fault acts on, resolved against the profile.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    /// Message `k` the plant sends: output `k` of the profile, or for `k` from the number of
    /// outputs on, the restbus's message `k - outputs` (see
    /// [`crate::bus::BusProfile::sent_message`]).
    Message(usize),
    /// An output quantity.
    Signal(Output),
    /// Nothing in particular.
    Nothing,
}

/// Why a fault cannot be built. The key is the suite file's field at fault.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum FaultError {
    /// The kind needs an output message.
    #[error("`{0}` needs a message")]
    NeedsMessage(&'static str),
    /// The kind needs an output quantity.
    #[error("`{0}` needs a signal")]
    NeedsSignal(&'static str),
    /// The message has no counter and checksum.
    #[error("the message has no counter and checksum to corrupt")]
    NotProtected,
    /// The profile does not carry the quantity.
    #[error("the signal is not carried by this bus profile")]
    NotCarried,
    /// A frame count on a kind that has none.
    #[error("`{0}` takes no count (only the checksum_* kinds do)")]
    NoCount(&'static str),
    /// The kind needs a finite value.
    #[error("`{0}` needs a finite value")]
    NeedsValue(&'static str),
    /// The value is out of the kind's range.
    #[error("{what} must be in {range}, not {value}")]
    OutOfRange {
        /// What the value is.
        what: &'static str,
        /// The range, as text.
        range: &'static str,
        /// The value given.
        value: f64,
    },
    /// An actuator time constant the model's RK4 step cannot carry.
    #[error(
        "a time constant of {tau_s} s is below the {min_s:.3e} s the model's RK4 step of {dt_s} s \
         can carry (RK4 damps a first-order lag only while the step is at most 2.785 time \
         constants)"
    )]
    LagBelowStep {
        /// The time constant given, s.
        tau_s: f64,
        /// The shortest the step carries, s.
        min_s: f64,
        /// The plant's step, s.
        dt_s: f64,
    },
}

impl FaultError {
    /// The suite file's key the error is about.
    pub fn key(&self) -> &'static str {
        match self {
            Self::NeedsMessage(_) | Self::NotProtected => "message",
            Self::NeedsSignal(_) | Self::NotCarried => "signal",
            Self::NeedsValue(_) | Self::OutOfRange { .. } | Self::LagBelowStep { .. } => "value",
            Self::NoCount(_) => "count",
        }
    }
}

impl FaultKind {
    /// The kind named `name` in a suite file.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|k| k.name() == name)
    }

    /// The kind of FAULT_CTRL code `code` (0, clear, is no kind).
    pub fn from_code(code: u8) -> Option<Self> {
        Self::ALL.iter().copied().find(|k| *k as u8 == code)
    }

    /// Its FAULT_CTRL code.
    pub fn code(self) -> u8 {
        self as u8
    }

    /// The fault of this kind on `target` with `value` (NaN when none is given), checked
    /// against `profile` and against the plant's step `dt_s`, s (an actuator lag the step cannot
    /// integrate is refused). Allocates nothing: the plant builds faults from FAULT_CTRL frames
    /// in its step.
    pub fn build(
        self,
        target: Target,
        value: f64,
        profile: &crate::bus::BusProfile,
        dt_s: f64,
    ) -> Result<Fault, FaultError> {
        let message = || match (self.target(), target) {
            (TargetKind::ProtectedMessage, Target::Message(k))
                if profile
                    .sent_message(k)
                    .is_none_or(|m| m.protected.is_none()) =>
            {
                Err(FaultError::NotProtected)
            }
            (_, Target::Message(k)) => Ok(k),
            _ => Err(FaultError::NeedsMessage(self.name())),
        };
        let signal = || match target {
            Target::Signal(q) if profile.output_message(q).is_none() => Err(FaultError::NotCarried),
            Target::Signal(q) => Ok(q),
            _ => Err(FaultError::NeedsSignal(self.name())),
        };
        let finite = || {
            if value.is_finite() {
                Ok(value)
            } else {
                Err(FaultError::NeedsValue(self.name()))
            }
        };
        let within = |what, range, lo: f64, hi: f64| {
            let v = finite()?;
            if v > lo && v <= hi {
                Ok(v)
            } else {
                Err(FaultError::OutOfRange {
                    what,
                    range,
                    value: v,
                })
            }
        };
        Ok(match self {
            Self::Drop => Fault::Drop(message()?),
            Self::Freeze => Fault::Freeze(message()?, false),
            Self::FreezeCounter => Fault::Freeze(message()?, true),
            Self::Bias => Fault::Signal(signal()?, SignalFault::Bias(finite()?)),
            Self::Scale => Fault::Signal(signal()?, SignalFault::Scale(finite()?)),
            Self::Stuck => Fault::Signal(signal()?, SignalFault::Stuck(finite()?)),
            Self::Noise => Fault::Signal(
                signal()?,
                SignalFault::Noise(within("a noise sigma", "(0, inf)", 0.0, f64::MAX)?),
            ),
            Self::Latency => Fault::Latency(
                within("a latency, ms,", "(0, 500]", 0.0, MAX_LATENCY_STEPS as f64)?.round() as u64,
            ),
            Self::WrongChecksum => Fault::WrongChecksum(message()?),
            Self::CounterFrozen => Fault::Counter(message()?, CounterFault::Frozen),
            Self::CounterJump => Fault::Counter(
                message()?,
                CounterFault::Jump(within("a counter jump", "(0, 1e6]", 0.0, 1e6)?.round() as u64),
            ),
            Self::TorqueStuck => Fault::Torque(TorqueFault::Stuck),
            Self::TorqueLimit => Fault::Torque(TorqueFault::Limit(within(
                "a torque limit, N m,",
                "(0, inf)",
                0.0,
                f64::MAX,
            )?)),
            Self::TorqueReversed => Fault::Torque(TorqueFault::Reversed),
            Self::TorqueLag => {
                let tau_s = within("a time constant, s,", "(0, 10]", 0.0, MAX_LAG_S)?;
                let min_s = dt_s / RK4_STABLE_REAL;
                if tau_s < min_s {
                    return Err(FaultError::LagBelowStep { tau_s, min_s, dt_s });
                }
                Fault::Torque(TorqueFault::Lag(tau_s))
            }
            Self::BusOff => Fault::BusOff,
            Self::SteeringLost => Fault::SteeringLost,
            Self::PeriodScale => Fault::PeriodScale(
                message()?,
                within("a period factor", "(0.1, 100]", 0.1 - 1e-12, 100.0)?,
            ),
            Self::ChecksumValue => {
                let v = within("a checksum value", "[0, 255]", -0.5, 255.0)?;
                if v.fract() != 0.0 {
                    return Err(FaultError::OutOfRange {
                        what: "a checksum value (a whole number)",
                        range: "[0, 255]",
                        value: v,
                    });
                }
                Fault::Checksum(message()?, ChecksumFault::Value(v as u8), 0)
            }
            Self::ChecksumFreeze => Fault::Checksum(message()?, ChecksumFault::Freeze, 0),
            Self::ChecksumRandom => Fault::Checksum(message()?, ChecksumFault::Random, 0),
            Self::ChecksumOffset => {
                let v = within("a checksum offset", "[1, 255]", 0.5, 255.0)?;
                if v.fract() != 0.0 {
                    return Err(FaultError::OutOfRange {
                        what: "a checksum offset (a whole number)",
                        range: "[1, 255]",
                        value: v,
                    });
                }
                Fault::Checksum(message()?, ChecksumFault::Offset(v as u8), 0)
            }
        })
    }

    /// Whether the kind takes a frame count (`count` in a suite, FAULT_CTRL's `Count`).
    pub fn takes_count(self) -> bool {
        matches!(
            self,
            Self::ChecksumValue
                | Self::ChecksumFreeze
                | Self::ChecksumRandom
                | Self::ChecksumOffset
        )
    }
}

impl Fault {
    /// Its kind, target and value (NaN when it has none): what [`FaultKind::build`] builds it
    /// from.
    pub fn parts(&self) -> (FaultKind, Target, f64) {
        let nan = f64::NAN;
        match *self {
            Self::Drop(k) => (FaultKind::Drop, Target::Message(k), nan),
            Self::Freeze(k, false) => (FaultKind::Freeze, Target::Message(k), nan),
            Self::Freeze(k, true) => (FaultKind::FreezeCounter, Target::Message(k), nan),
            Self::Signal(q, f) => {
                let (kind, v) = match f {
                    SignalFault::Bias(v) => (FaultKind::Bias, v),
                    SignalFault::Scale(v) => (FaultKind::Scale, v),
                    SignalFault::Stuck(v) => (FaultKind::Stuck, v),
                    SignalFault::Noise(v) => (FaultKind::Noise, v),
                };
                (kind, Target::Signal(q), v)
            }
            Self::Latency(d) => (FaultKind::Latency, Target::Nothing, d as f64),
            Self::WrongChecksum(k) => (FaultKind::WrongChecksum, Target::Message(k), nan),
            Self::Counter(k, CounterFault::Frozen) => {
                (FaultKind::CounterFrozen, Target::Message(k), nan)
            }
            Self::Counter(k, CounterFault::Jump(by)) => {
                (FaultKind::CounterJump, Target::Message(k), by as f64)
            }
            Self::Torque(TorqueFault::Stuck) => (FaultKind::TorqueStuck, Target::Nothing, nan),
            Self::Torque(TorqueFault::Limit(v)) => (FaultKind::TorqueLimit, Target::Nothing, v),
            Self::Torque(TorqueFault::Reversed) => {
                (FaultKind::TorqueReversed, Target::Nothing, nan)
            }
            Self::Torque(TorqueFault::Lag(v)) => (FaultKind::TorqueLag, Target::Nothing, v),
            Self::BusOff => (FaultKind::BusOff, Target::Nothing, nan),
            Self::SteeringLost => (FaultKind::SteeringLost, Target::Nothing, nan),
            Self::PeriodScale(k, f) => (FaultKind::PeriodScale, Target::Message(k), f),
            Self::Checksum(k, c, _) => {
                let (kind, v) = match c {
                    ChecksumFault::Value(v) => (FaultKind::ChecksumValue, f64::from(v)),
                    ChecksumFault::Freeze => (FaultKind::ChecksumFreeze, nan),
                    ChecksumFault::Random => (FaultKind::ChecksumRandom, nan),
                    ChecksumFault::Offset(v) => (FaultKind::ChecksumOffset, f64::from(v)),
                };
                (kind, Target::Message(k), v)
            }
        }
    }

    /// Its frame count (0: every frame of the window; only checksum faults have one).
    pub fn count(&self) -> u8 {
        match *self {
            Self::Checksum(_, _, n) => n,
            _ => 0,
        }
    }

    /// The fault with frame count `count` (0: every frame), for the kinds that take one.
    pub fn with_count(self, count: u8) -> Result<Self, FaultError> {
        match self {
            Self::Checksum(k, c, _) => Ok(Self::Checksum(k, c, count)),
            _ if count == 0 => Ok(self),
            other => Err(FaultError::NoCount(other.parts().0.name())),
        }
    }
}

/// The schedule and what its faults hold while active. Built before the run; no allocation in
/// the step. With [`accept_remote`](Self::accept_remote) it also holds faults set over the bus
/// (FAULT_CTRL) in [`REMOTE_SLOTS`] slots: a slot is first set (its fault), then scheduled (its
/// window), and acts like a scheduled fault from then on.
#[derive(Debug, Clone)]
pub struct Injector {
    faults: Vec<Active>,
    rng: SmallRng,
    /// The outputs of the last `MAX_LATENCY_STEPS` steps, for injected latency (empty without).
    history: Vec<OutputValues>,
    step: u64,
    /// The fault each remote slot is set to (scheduled or not).
    remote: Box<[Option<Fault>; REMOTE_SLOTS]>,
    /// Whether faults come over the bus too ([`Injector::accept_remote`]).
    accepts_remote: bool,
}

#[derive(Debug, Clone)]
struct Active {
    s: Scheduled,
    /// The remote slot that scheduled it, if one did.
    slot: Option<usize>,
    /// What the fault holds since it became active (cleared when it ends): the frozen outputs,
    /// the stuck torque, the frozen counter value or the jump's offset so far.
    held: Option<OutputValues>,
    torque: Option<[f64; 2]>,
    counter: Option<u64>,
    /// A checksum fault's frames corrupted so far and its held byte.
    frames: u32,
    byte: Option<u8>,
    on: bool,
}

impl Active {
    fn new(s: Scheduled, slot: Option<usize>) -> Self {
        Self {
            s,
            slot,
            held: None,
            torque: None,
            counter: None,
            frames: 0,
            byte: None,
            on: false,
        }
    }
}

/// Why a remote slot cannot be scheduled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SlotError {
    /// The slot number is not below [`REMOTE_SLOTS`].
    #[error("there is no fault slot {0}")]
    NoSuchSlot(usize),
    /// The slot was scheduled before a fault was set in it.
    #[error("fault slot {0} has no fault to schedule")]
    Empty(usize),
    /// A frame count for a slot whose fault takes none.
    #[error("fault slot {0}'s fault takes no frame count (only the checksum_* kinds do)")]
    NoCount(usize),
    /// The injector does not take faults over the bus.
    #[error("the plant takes no faults over the bus")]
    NotAccepted,
}

impl Default for Injector {
    fn default() -> Self {
        Self::new(Vec::new(), 0)
    }
}

impl Injector {
    /// An injector for `schedule`, noise seeded with `seed`.
    pub fn new(schedule: Vec<Scheduled>, seed: u64) -> Self {
        let latency = schedule
            .iter()
            .any(|s| matches!(s.fault, Fault::Latency(_)));
        let mut i = Self {
            faults: schedule.into_iter().map(|s| Active::new(s, None)).collect(),
            rng: SmallRng::seed_from_u64(seed),
            history: Vec::new(),
            step: 0,
            remote: Box::new([None; REMOTE_SLOTS]),
            accepts_remote: false,
        };
        if latency {
            i.keep_history();
        }
        i
    }

    fn keep_history(&mut self) {
        if self.history.is_empty() {
            self.history = vec![OutputValues::default(); MAX_LATENCY_STEPS as usize + 1];
        }
    }

    /// Makes room for faults set over the bus: preallocates what they may need (the slots'
    /// entries and the latency history), so that setting one in the step allocates nothing.
    pub fn accept_remote(&mut self) {
        self.keep_history();
        self.faults.reserve(REMOTE_SLOTS);
        self.accepts_remote = true;
    }

    /// Whether the injector takes faults over the bus.
    pub fn accepts_remote(&self) -> bool {
        self.accepts_remote
    }

    /// Sets remote slot `slot` to `fault`, not yet scheduled (a scheduled fault in it ends).
    pub fn set_slot(&mut self, slot: usize, fault: Fault) -> Result<(), SlotError> {
        if !self.accepts_remote {
            return Err(SlotError::NotAccepted);
        }
        self.clear_slot(slot)?;
        self.remote[slot] = Some(fault);
        Ok(())
    }

    /// Schedules remote slot `slot`'s fault over model steps `[from_step, to_step)`.
    pub fn schedule_slot(
        &mut self,
        slot: usize,
        from_step: u64,
        to_step: u64,
    ) -> Result<(), SlotError> {
        if !self.accepts_remote {
            return Err(SlotError::NotAccepted);
        }
        let fault = self
            .remote
            .get(slot)
            .ok_or(SlotError::NoSuchSlot(slot))?
            .ok_or(SlotError::Empty(slot))?;
        self.faults.retain(|a| a.slot != Some(slot));
        self.faults.push(Active::new(
            Scheduled {
                fault,
                from_step,
                to_step,
            },
            Some(slot),
        ));
        Ok(())
    }

    /// Empties remote slot `slot`: its fault ends now.
    pub fn clear_slot(&mut self, slot: usize) -> Result<(), SlotError> {
        *self
            .remote
            .get_mut(slot)
            .ok_or(SlotError::NoSuchSlot(slot))? = None;
        self.faults.retain(|a| a.slot != Some(slot));
        Ok(())
    }

    /// Whether the published values go through [`sensors`](Self::sensors): there is a fault,
    /// or a latency history to keep.
    pub fn is_empty(&self) -> bool {
        self.faults.is_empty() && self.history.is_empty()
    }

    /// The actuators' time constant an active lag fault sets, s.
    pub fn actuator_lag(&self) -> Option<f64> {
        self.active().find_map(|a| match a.s.fault {
            Fault::Torque(TorqueFault::Lag(tau)) => Some(tau),
            _ => None,
        })
    }

    /// Moves to model step `step` (the step the tick runs, or the last one when not running):
    /// switches faults on and off. Returns whether any fault is active.
    pub fn at(&mut self, step: u64) -> bool {
        self.step = step;
        let mut any = false;
        for a in &mut self.faults {
            let on = (a.s.from_step..a.s.to_step).contains(&step);
            if on != a.on {
                a.on = on;
                (a.held, a.torque, a.counter) = (None, None, None);
                (a.frames, a.byte) = (0, None);
            }
            any |= on;
        }
        any
    }

    /// Whether the plant should ignore a steering frame now.
    pub fn steering_lost(&self) -> bool {
        self.active()
            .any(|a| matches!(a.s.fault, Fault::SteeringLost))
    }

    /// The bar torque the actuators deliver for command `cmd` (N m per axle).
    pub fn torque(&mut self, cmd: [f64; 2]) -> [f64; 2] {
        let mut t = cmd;
        for a in self.faults.iter_mut().filter(|a| a.on) {
            let Fault::Torque(f) = a.s.fault else {
                continue;
            };
            match f {
                TorqueFault::Stuck => t = *a.torque.get_or_insert(cmd),
                TorqueFault::Limit(max) => t = t.map(|x| x.clamp(-max, max)),
                TorqueFault::Reversed => t = t.map(|x| -x),
                TorqueFault::Lag(_) => {}
            }
        }
        t
    }

    /// Corrupts the published values (`values`, in bus units) as the sensor faults say, and
    /// replaces them with an older step's for injected latency.
    pub fn sensors(&mut self, values: &mut OutputValues) {
        if !self.history.is_empty() {
            let n = self.history.len() as u64;
            self.history[(self.step % n) as usize] = *values;
            let delay = self
                .active()
                .filter_map(|a| match a.s.fault {
                    Fault::Latency(d) => Some(d.min(MAX_LATENCY_STEPS)),
                    _ => None,
                })
                .max();
            if let Some(d) = delay {
                *values = self.history[(self.step.saturating_sub(d) % n) as usize];
            }
        }
        for k in 0..self.faults.len() {
            if !self.faults[k].on {
                continue;
            }
            if let Fault::Signal(q, f) = self.faults[k].s.fault {
                let v = values.get(q);
                let corrupted = match f {
                    SignalFault::Bias(b) => v + b,
                    SignalFault::Scale(s) => v * s,
                    SignalFault::Stuck(x) => x,
                    SignalFault::Noise(sigma) => {
                        let n =
                            Normal::new(0.0, sigma.abs()).map_or(0.0, |n| n.sample(&mut self.rng));
                        v + n
                    }
                };
                values.set(q, corrupted);
            }
        }
    }

    /// What output message `k` is encoded from: the values of the freeze's start while frozen,
    /// else `values`.
    pub fn values_for<'a>(&'a mut self, k: usize, values: &'a OutputValues) -> &'a OutputValues {
        let i = self
            .faults
            .iter()
            .position(|a| a.on && matches!(a.s.fault, Fault::Freeze(m, _) if m == k));
        match i {
            Some(i) => self.faults[i].held.get_or_insert(*values),
            None => values,
        }
    }

    /// Whether output message `k` is sent at all now.
    pub fn sends(&self, k: usize) -> bool {
        !self.active().any(|a| match a.s.fault {
            Fault::BusOff => true,
            Fault::Drop(m) => m == k,
            _ => false,
        })
    }

    /// The counter value output message `k` is encoded with, for its own next value `next`.
    pub fn counter(&mut self, k: usize, next: u64) -> u64 {
        let mut c = next;
        for a in self.faults.iter_mut().filter(|a| a.on) {
            match a.s.fault {
                Fault::Counter(m, CounterFault::Frozen) | Fault::Freeze(m, true) if m == k => {
                    c = *a.counter.get_or_insert(next);
                }
                Fault::Counter(m, CounterFault::Jump(by)) if m == k => {
                    let offset = a.counter.unwrap_or(0) + by;
                    a.counter = Some(offset);
                    c = next.wrapping_add(offset);
                }
                _ => {}
            }
        }
        c
    }

    /// Damages an encoded frame of message `k` (a wrong checksum, a checksum fault) whose
    /// checksum is byte `checksum_byte`. Allocates nothing.
    pub fn damage(&mut self, k: usize, frame: &mut Frame, checksum_byte: Option<usize>) {
        let Some(b) = checksum_byte.filter(|&b| b < frame.data().len()) else {
            return;
        };
        let right = frame.data()[b];
        let mut byte = right;
        let mut changed = false;
        for a in self.faults.iter_mut().filter(|a| a.on) {
            match a.s.fault {
                Fault::WrongChecksum(m) if m == k => {
                    byte ^= 0x5A;
                    changed = true;
                }
                Fault::Checksum(m, c, count) if m == k => {
                    if count > 0 && a.frames >= u32::from(count) {
                        continue;
                    }
                    a.frames += 1;
                    changed = true;
                    byte = match c {
                        ChecksumFault::Value(v) => v,
                        ChecksumFault::Freeze => *a.byte.get_or_insert(right),
                        ChecksumFault::Random => {
                            let r: u8 = rand::Rng::random(&mut self.rng);
                            if r == right { r.wrapping_add(1) } else { r }
                        }
                        ChecksumFault::Offset(o) => right.wrapping_add(o),
                    };
                }
                _ => {}
            }
        }
        if !changed {
            return;
        }
        let mut data = [0u8; 64];
        let n = frame.data().len();
        data[..n].copy_from_slice(frame.data());
        data[b] = byte;
        let damaged = if frame.is_fd() {
            Frame::fd(frame.can_id(), &data[..n], frame.bitrate_switch())
        } else {
            Frame::classic(frame.can_id(), &data[..n])
        };
        if let Ok(f) = damaged {
            *frame = f;
        }
    }

    /// The factor an active period fault scales message `k`'s period by.
    pub fn period_scale(&self, k: usize) -> Option<f64> {
        self.active().find_map(|a| match a.s.fault {
            Fault::PeriodScale(m, f) if m == k => Some(f),
            _ => None,
        })
    }

    /// Sets the frame count of remote slot `slot`'s fault (a checksum fault's; 0: every frame),
    /// scheduled or not.
    pub fn count_slot(&mut self, slot: usize, count: u8) -> Result<(), SlotError> {
        let fault = self
            .remote
            .get(slot)
            .ok_or(SlotError::NoSuchSlot(slot))?
            .ok_or(SlotError::Empty(slot))?;
        let counted = fault
            .with_count(count)
            .map_err(|_| SlotError::NoCount(slot))?;
        self.remote[slot] = Some(counted);
        for a in self.faults.iter_mut().filter(|a| a.slot == Some(slot)) {
            a.s.fault = counted;
        }
        Ok(())
    }

    fn active(&self) -> impl Iterator<Item = &Active> {
        self.faults.iter().filter(|a| a.on)
    }
}

/// The injector on the restbus's messages: the restbus's message `k` is the injector's message
/// `base + k` (`base` the number of the profile's outputs, see
/// [`crate::bus::BusProfile::sent_message`]).
#[derive(Debug)]
pub struct OnRestbus<'a> {
    /// The injector.
    pub inject: &'a mut Injector,
    /// The number of the profile's outputs.
    pub base: usize,
}

impl crate::bus::restbus::Disturb for OnRestbus<'_> {
    fn values_for<'a>(&'a mut self, k: usize, values: &'a OutputValues) -> &'a OutputValues {
        self.inject.values_for(self.base + k, values)
    }
    fn period_scale(&self, k: usize) -> Option<f64> {
        self.inject.period_scale(self.base + k)
    }
    fn sends(&self, k: usize) -> bool {
        self.inject.sends(self.base + k)
    }
    fn counter(&mut self, k: usize, next: u64) -> u64 {
        self.inject.counter(self.base + k, next)
    }
    fn damage(&mut self, k: usize, frame: &mut Frame, checksum_byte: Option<usize>) {
        self.inject.damage(self.base + k, frame, checksum_byte);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one(fault: Fault) -> Injector {
        Injector::new(
            vec![Scheduled {
                fault,
                from_step: 10,
                to_step: 20,
            }],
            7,
        )
    }

    #[test]
    fn a_fault_acts_only_in_its_window() {
        let mut i = one(Fault::Torque(TorqueFault::Reversed));
        assert!(!i.at(9));
        assert_eq!(i.torque([100.0, -50.0]), [100.0, -50.0]);
        assert!(i.at(10));
        assert_eq!(i.torque([100.0, -50.0]), [-100.0, 50.0]);
        assert!(i.at(19));
        assert!(!i.at(20));
        assert_eq!(i.torque([100.0, -50.0]), [100.0, -50.0]);
    }

    #[test]
    fn stuck_torque_holds_the_command_of_the_fault_start() {
        let mut i = one(Fault::Torque(TorqueFault::Stuck));
        i.at(10);
        assert_eq!(i.torque([300.0, 200.0]), [300.0, 200.0]);
        i.at(11);
        assert_eq!(i.torque([0.0, 0.0]), [300.0, 200.0]);
        i.at(20);
        assert_eq!(i.torque([0.0, 0.0]), [0.0, 0.0]);
    }

    #[test]
    fn sensor_faults_change_the_bus_values() {
        let mut i = one(Fault::Signal(Output::RollAngle, SignalFault::Bias(2.0)));
        let mut v = OutputValues::default();
        v.set(Output::RollAngle, 1.0);
        i.at(10);
        i.sensors(&mut v);
        assert_eq!(v.get(Output::RollAngle), 3.0);
        // Noise is seeded: the same schedule gives the same values.
        let noisy = |seed| {
            let mut i = Injector::new(
                vec![Scheduled {
                    fault: Fault::Signal(Output::RollAngle, SignalFault::Noise(0.1)),
                    from_step: 0,
                    to_step: 100,
                }],
                seed,
            );
            (0..100)
                .map(|k| {
                    i.at(k);
                    let mut v = OutputValues::default();
                    v.set(Output::RollAngle, 0.0);
                    i.sensors(&mut v);
                    v.get(Output::RollAngle)
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(noisy(1), noisy(1));
        assert_ne!(noisy(1), noisy(2));
        let sd = (noisy(1).iter().map(|x| x * x).sum::<f64>() / 100.0).sqrt();
        assert!((0.05..0.2).contains(&sd), "{sd}");
    }

    #[test]
    fn latency_publishes_an_older_step() {
        let mut i = one(Fault::Latency(3));
        for step in 0..15 {
            i.at(step);
            let mut v = OutputValues::default();
            v.set(Output::RollAngle, step as f64);
            i.sensors(&mut v);
            let expected = if step >= 10 { step - 3 } else { step };
            assert_eq!(v.get(Output::RollAngle), expected as f64, "step {step}");
        }
    }

    #[test]
    fn counters_freeze_and_jump_and_messages_drop() {
        let mut i = one(Fault::Counter(0, CounterFault::Frozen));
        i.at(10);
        assert_eq!(i.counter(0, 5), 5);
        assert_eq!(i.counter(0, 6), 5);
        assert_eq!(i.counter(1, 6), 6);
        let mut i = one(Fault::Counter(0, CounterFault::Jump(2)));
        i.at(10);
        assert_eq!(i.counter(0, 5), 7);
        assert_eq!(i.counter(0, 6), 10);
        let mut i = one(Fault::Drop(3));
        i.at(10);
        assert!(!i.sends(3) && i.sends(2));
        let mut i = one(Fault::BusOff);
        i.at(10);
        assert!(!i.sends(0) && !i.sends(5));
    }
}
