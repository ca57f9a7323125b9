//! Receive supervision of the ECU's commands: every frame that reaches the plant is either
//! turned into a [`Command`] or rejected with a reason, counted by kind, and raised as a fault
//! bit for the next `PLANT_STATUS`.
//!
//! Pure: time comes in as `now_ns` (any monotonic nanosecond clock; pass the frame's receive
//! timestamp when the transport has one, else the time it was read). Fixed-size state, no
//! allocation, no panics on any frame or any sequence of times (time going backwards included).
//!
//! Checks, in order, each ending the frame's journey when it fails:
//! 1. identifier: one of STEER_CMD, ABAR_CMD, PLANT_CTRL, else `UnknownId`;
//! 2. rate: at most `flood_rate_factor` times the nominal rate, with a burst allowance of
//!    `flood_burst` frames (a generic cell-rate algorithm, so a loop stall that delivers a few
//!    queued frames at once is not a flood but a sender at 10x is, within a few ms), else
//!    `Flood`; the excess is dropped before any other work;
//! 3. DLC as in the DBC, else `WrongDlc`;
//! 4. protected messages: CRC-8/SAE-J1850 in byte 7, else `BadChecksum`; then the counter must
//!    step by one: a repeat is `CounterFrozen`, another step `CounterJump` (the next frame is
//!    judged against the jumped-to value, so one lost frame costs one rejection, not all);
//! 5. every signal within its DBC `[min|max]` (and enums naming a known value), else
//!    `OutOfRange`.
//!
//! The first frame of a command, and the first after a timeout, is accepted with any counter.

use super::codec::{Codec, DecodeError, MessageLayout};
use super::e2e::{self, CounterStep};
use super::faults::FaultBits;
use super::frame::Frame;
use super::messages::{
    AbarCmd, AbarCmdLayout, PlantCtrl, PlantCtrlLayout, SteerCmd, SteerCmdLayout,
};

/// An accepted command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// A road-wheel angle.
    Steer(SteerCmd),
    /// Active bar torques.
    Abar(AbarCmd),
    /// Run state, speed set-point, bar mode.
    Ctrl(PlantCtrl),
}

/// Which command message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CommandKind {
    /// STEER_CMD.
    Steer,
    /// ABAR_CMD.
    Abar,
    /// PLANT_CTRL.
    Ctrl,
}

impl CommandKind {
    /// All command kinds.
    pub const ALL: [Self; 3] = [Self::Steer, Self::Abar, Self::Ctrl];

    fn index(self) -> usize {
        match self {
            Self::Steer => 0,
            Self::Abar => 1,
            Self::Ctrl => 2,
        }
    }
}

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

    /// The `PLANT_STATUS` fault bit this kind raises.
    pub fn fault(self) -> FaultBits {
        match self {
            Self::UnknownId => FaultBits::UNKNOWN_ID,
            Self::Flood => FaultBits::FLOOD,
            Self::WrongDlc => FaultBits::BAD_DLC,
            Self::BadChecksum => FaultBits::BAD_CHECKSUM,
            Self::CounterJump => FaultBits::COUNTER_JUMP,
            Self::CounterFrozen => FaultBits::COUNTER_FROZEN,
            Self::OutOfRange => FaultBits::OUT_OF_RANGE,
        }
    }

    fn index(self) -> usize {
        match self {
            Self::UnknownId => 0,
            Self::Flood => 1,
            Self::WrongDlc => 2,
            Self::BadChecksum => 3,
            Self::CounterJump => 4,
            Self::CounterFrozen => 5,
            Self::OutOfRange => 6,
        }
    }
}

/// Why a frame was not accepted (plain data; format it off the loop thread).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Rejection {
    /// Not an identifier the plant reads.
    #[error("unknown CAN ID 0x{id:03X}")]
    UnknownId {
        /// The frame's identifier.
        id: u16,
    },
    /// Arrived faster than the flood limit; dropped unread.
    #[error("{command:?} flood: dropped")]
    Flood {
        /// Which command.
        command: CommandKind,
    },
    /// Wrong number of data bytes.
    #[error("{command:?} with {dlc} data bytes")]
    WrongDlc {
        /// Which command.
        command: CommandKind,
        /// The frame's DLC.
        dlc: u8,
    },
    /// Checksum mismatch.
    #[error("{command:?} checksum 0x{found:02X}, expected 0x{expected:02X}")]
    BadChecksum {
        /// Which command.
        command: CommandKind,
        /// CRC of bytes 0-6.
        expected: u8,
        /// Byte 7.
        found: u8,
    },
    /// Counter stepped by more than one.
    #[error("{command:?} counter jumped from {previous} to {counter}")]
    CounterJump {
        /// Which command.
        command: CommandKind,
        /// The counter of the previous good frame.
        previous: u8,
        /// This frame's counter.
        counter: u8,
    },
    /// Counter repeated.
    #[error("{command:?} counter frozen at {counter}")]
    CounterFrozen {
        /// Which command.
        command: CommandKind,
        /// The repeated counter.
        counter: u8,
    },
    /// A value outside its DBC range.
    #[error("{command:?} {signal} = {value} out of range")]
    OutOfRange {
        /// Which command.
        command: CommandKind,
        /// DBC signal name.
        signal: &'static str,
        /// Physical value in DBC units.
        value: f64,
    },
}

impl Rejection {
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
        }
    }
}

/// Limits of the supervision.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RxConfig {
    /// A command may arrive at up to this many times its nominal rate (default 3).
    pub flood_rate_factor: u32,
    /// Frames a command may arrive back-to-back beyond that rate (default 30: a 30 ms loop
    /// stall on STEER_CMD's 1 ms period still passes, as stalls of that size happen on a
    /// non-RT kernel).
    pub flood_burst: u32,
    /// A command times out after this many of its periods with no accepted frame (default 10).
    pub timeout_periods: u32,
}

impl Default for RxConfig {
    fn default() -> Self {
        Self {
            flood_rate_factor: 3,
            flood_burst: 30,
            timeout_periods: 10,
        }
    }
}

/// Cumulative counts since start.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RxCounts {
    accepted: [u64; 3],
    rejected: [u64; 7],
    error_frames: u64,
    timeouts: [u64; 3],
}

impl RxCounts {
    /// Frames of `kind` accepted.
    pub fn accepted(&self, kind: CommandKind) -> u64 {
        self.accepted[kind.index()]
    }

    /// Frames rejected as `kind`.
    pub fn rejected(&self, kind: RejectKind) -> u64 {
        self.rejected[kind.index()]
    }

    /// All rejected frames.
    pub fn rejected_total(&self) -> u64 {
        self.rejected.iter().sum()
    }

    /// Error frames the transport reported.
    pub fn error_frames(&self) -> u64 {
        self.error_frames
    }

    /// Times `kind` went from fresh to timed out.
    pub fn timeouts(&self, kind: CommandKind) -> u64 {
        self.timeouts[kind.index()]
    }
}

/// Which commands are timed out now.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TimedOut([bool; 3]);

impl TimedOut {
    /// Whether `kind` is timed out.
    pub fn contains(&self, kind: CommandKind) -> bool {
        self.0[kind.index()]
    }

    /// Whether any command is timed out.
    pub fn any(&self) -> bool {
        self.0.iter().any(|&t| t)
    }
}

#[derive(Debug, Clone, Copy)]
struct Channel {
    id: u16,
    period_ns: u64,
    emission_ns: u64,
    tolerance_ns: u64,
    /// Theoretical arrival time of the rate limiter.
    tat_ns: u64,
    last_counter: Option<u8>,
    last_accepted_ns: Option<u64>,
    required_since_ns: Option<u64>,
    timed_out: bool,
}

impl Channel {
    fn new(msg: &MessageLayout, config: &RxConfig) -> Self {
        let period_ns = u64::try_from(msg.period().as_nanos()).unwrap_or(u64::MAX);
        let emission_ns = (period_ns / u64::from(config.flood_rate_factor.max(1))).max(1);
        Self {
            id: msg.id(),
            period_ns,
            emission_ns,
            tolerance_ns: emission_ns.saturating_mul(u64::from(config.flood_burst)),
            tat_ns: 0,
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

/// Supervises the commands the plant receives. See the module doc for the checks.
#[derive(Debug, Clone)]
pub struct RxSupervisor {
    steer: SteerCmdLayout,
    abar: AbarCmdLayout,
    ctrl: PlantCtrlLayout,
    channels: [Channel; 3],
    timeout_periods: u64,
    counts: RxCounts,
    window: FaultBits,
}

impl RxSupervisor {
    /// A supervisor for the command layouts of `codec`. By default no command is required:
    /// see [`set_required`](Self::set_required).
    pub fn new(codec: &Codec, config: RxConfig) -> Self {
        let l = &codec.layouts;
        Self {
            steer: l.steer_cmd,
            abar: l.abar_cmd,
            ctrl: l.plant_ctrl,
            channels: [
                Channel::new(&l.steer_cmd.msg, &config),
                Channel::new(&l.abar_cmd.msg, &config),
                Channel::new(&l.plant_ctrl.msg, &config),
            ],
            timeout_periods: u64::from(config.timeout_periods),
            counts: RxCounts::default(),
            window: FaultBits::NONE,
        }
    }

    /// Judges one received frame.
    pub fn accept(&mut self, frame: &Frame, now_ns: u64) -> Result<Command, Rejection> {
        let result = self.judge(frame, now_ns);
        match &result {
            Ok(cmd) => {
                let kind = match cmd {
                    Command::Steer(_) => CommandKind::Steer,
                    Command::Abar(_) => CommandKind::Abar,
                    Command::Ctrl(_) => CommandKind::Ctrl,
                };
                self.counts.accepted[kind.index()] += 1;
            }
            Err(r) => {
                let kind = r.kind();
                self.counts.rejected[kind.index()] += 1;
                self.window |= kind.fault();
            }
        }
        result
    }

    fn judge(&mut self, frame: &Frame, now_ns: u64) -> Result<Command, Rejection> {
        let id = frame.id();
        let Some(command) = CommandKind::ALL
            .into_iter()
            .find(|k| u32::from(self.channels[k.index()].id) == id)
        else {
            return Err(Rejection::UnknownId { id: id as u16 });
        };
        let ch = &mut self.channels[command.index()];
        if !ch.conforms(now_ns) {
            return Err(Rejection::Flood { command });
        }
        let msg = match command {
            CommandKind::Steer => &self.steer.msg,
            CommandKind::Abar => &self.abar.msg,
            CommandKind::Ctrl => &self.ctrl.msg,
        };
        let data = msg.open_payload(frame).map_err(|_| Rejection::WrongDlc {
            command,
            dlc: frame.len() as u8,
        })?;
        if msg.is_protected() {
            e2e::verify(&data).map_err(|(expected, found)| Rejection::BadChecksum {
                command,
                expected,
                found,
            })?;
            let counter = msg.counter_of(&data);
            if let Some(previous) = ch.last_counter {
                match e2e::counter_step(previous, counter) {
                    CounterStep::Next => {}
                    CounterStep::Repeated => {
                        return Err(Rejection::CounterFrozen { command, counter });
                    }
                    CounterStep::Jumped { .. } => {
                        ch.last_counter = Some(counter);
                        return Err(Rejection::CounterJump {
                            command,
                            previous,
                            counter,
                        });
                    }
                }
            }
            ch.last_counter = Some(counter);
        }
        let decoded = match command {
            CommandKind::Steer => self.steer.read(&data).map(Command::Steer),
            CommandKind::Abar => self.abar.read(&data).map(Command::Abar),
            CommandKind::Ctrl => self.ctrl.read(&data).map(Command::Ctrl),
        };
        let cmd = decoded.map_err(|e| match e {
            DecodeError::OutOfRange { signal, value, .. } => Rejection::OutOfRange {
                command,
                signal,
                value,
            },
            // `read` judges only signal values; identifier, DLC and checksum were checked above.
            _ => Rejection::OutOfRange {
                command,
                signal: "?",
                value: f64::NAN,
            },
        })?;
        let ch = &mut self.channels[command.index()];
        ch.last_accepted_ns = Some(now_ns);
        ch.timed_out = false;
        Ok(cmd)
    }

    /// Counts error frames that the transport reported, and raises `ErrorFrame`.
    pub fn note_error_frames(&mut self, count: u64) {
        if count > 0 {
            self.counts.error_frames = self.counts.error_frames.saturating_add(count);
            self.window |= FaultBits::ERROR_FRAME;
        }
    }

    /// Marks whether the plant needs `kind` now (for example ABAR_CMD only while the bar mode is
    /// Active). A required command that is missing raises `CommandTimeout`, counting from the
    /// later of its last accepted frame and `now_ns`.
    pub fn set_required(&mut self, kind: CommandKind, required: bool, now_ns: u64) {
        let ch = &mut self.channels[kind.index()];
        match (required, ch.required_since_ns) {
            (true, None) => ch.required_since_ns = Some(now_ns),
            (false, _) => ch.required_since_ns = None,
            (true, Some(_)) => {}
        }
    }

    /// Which commands have had no accepted frame for `timeout_periods` of their periods (a
    /// command never received and not required is not timed out). Call once per tick: a
    /// timed-out required command raises `CommandTimeout` in every window it stays so, and a
    /// timed-out command's counter is forgotten so that its next frame resynchronises.
    pub fn check_timeouts(&mut self, now_ns: u64) -> TimedOut {
        let mut out = TimedOut::default();
        for kind in CommandKind::ALL {
            let ch = &mut self.channels[kind.index()];
            let reference = match (ch.last_accepted_ns, ch.required_since_ns) {
                (Some(a), Some(r)) => Some(a.max(r)),
                (a, r) => a.or(r),
            };
            let Some(reference) = reference else {
                continue;
            };
            let limit = ch.period_ns.saturating_mul(self.timeout_periods);
            if now_ns.saturating_sub(reference) <= limit {
                continue;
            }
            if !ch.timed_out {
                ch.timed_out = true;
                ch.last_counter = None;
                self.counts.timeouts[kind.index()] += 1;
            }
            if ch.required_since_ns.is_some() {
                self.window |= FaultBits::COMMAND_TIMEOUT;
            }
            out.0[kind.index()] = true;
        }
        out
    }

    /// The fault bits raised since the previous call, for the next `PLANT_STATUS`; clears them.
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

    fn setup() -> (Codec, RxSupervisor) {
        let codec = Codec::embedded().unwrap();
        let sup = RxSupervisor::new(&codec, RxConfig::default());
        (codec, sup)
    }

    fn steer(codec: &Codec, deg: f64, counter: u8) -> Frame {
        codec.encode(&SteerCmd {
            road_wheel_angle: deg.to_radians(),
            counter,
        })
    }

    #[test]
    fn accepts_a_good_stream() {
        let (codec, mut sup) = setup();
        for i in 0..100u64 {
            let r = sup.accept(&steer(&codec, 5.0, (i % 16) as u8), i * MS);
            assert!(matches!(r, Ok(Command::Steer(_))), "{i}: {r:?}");
        }
        assert_eq!(sup.counts().accepted(CommandKind::Steer), 100);
        assert_eq!(sup.counts().rejected_total(), 0);
        assert!(sup.take_window_faults().is_empty());
    }

    #[test]
    fn each_bad_input_is_rejected_counted_and_latched() {
        let (codec, mut sup) = setup();
        let mut t = 0;
        let mut next = |sup: &mut RxSupervisor, f: &Frame| {
            t += MS;
            sup.accept(f, t)
        };
        assert!(next(&mut sup, &steer(&codec, 1.0, 0)).is_ok());

        let unknown = Frame::new(0x7FF, &[1, 2]).unwrap();
        assert_eq!(
            next(&mut sup, &unknown),
            Err(Rejection::UnknownId { id: 0x7FF })
        );
        let short = Frame::new(0x100, &[0; 5]).unwrap();
        assert_eq!(
            next(&mut sup, &short).unwrap_err().kind(),
            RejectKind::WrongDlc
        );
        let mut bytes = [0u8; 8];
        bytes.copy_from_slice(steer(&codec, 1.0, 1).data());
        bytes[7] ^= 0xFF;
        let corrupt = Frame::new(0x100, &bytes).unwrap();
        assert_eq!(
            next(&mut sup, &corrupt).unwrap_err().kind(),
            RejectKind::BadChecksum
        );
        assert!(next(&mut sup, &steer(&codec, 1.0, 1)).is_ok());
        assert_eq!(
            next(&mut sup, &steer(&codec, 1.0, 1)),
            Err(Rejection::CounterFrozen {
                command: CommandKind::Steer,
                counter: 1
            })
        );
        assert_eq!(
            next(&mut sup, &steer(&codec, 1.0, 5)).unwrap_err().kind(),
            RejectKind::CounterJump
        );
        // Resynchronised on the jumped-to value.
        assert!(next(&mut sup, &steer(&codec, 1.0, 6)).is_ok());
        match next(&mut sup, &steer(&codec, 90.0, 7)) {
            Err(Rejection::OutOfRange { signal, value, .. }) => {
                assert_eq!(signal, "RoadWheelAngle");
                assert!((value - 90.0).abs() < 1e-6);
            }
            other => panic!("{other:?}"),
        }
        sup.note_error_frames(2);

        let c = sup.counts();
        for kind in [
            RejectKind::UnknownId,
            RejectKind::WrongDlc,
            RejectKind::BadChecksum,
            RejectKind::CounterFrozen,
            RejectKind::CounterJump,
            RejectKind::OutOfRange,
        ] {
            assert_eq!(c.rejected(kind), 1, "{kind:?}");
        }
        assert_eq!(c.rejected(RejectKind::Flood), 0);
        assert_eq!(c.error_frames(), 2);
        assert_eq!(c.accepted(CommandKind::Steer), 3);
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
    fn a_flood_at_ten_times_is_detected_and_trimmed_to_the_limit() {
        let (codec, mut sup) = setup();
        // 1 s of STEER_CMD every 100 us (10 kHz, nominal 1 kHz); the same frame each time,
        // as a babbling sender would send it.
        let frame = steer(&codec, 1.0, 0);
        let mut flood_at = None;
        let mut passed = 0u64;
        for i in 0..10_000u64 {
            let now = i * 100_000;
            match sup.accept(&frame, now) {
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
        let (codec, mut sup) = setup();
        // 30 queued frames read in one go, at the same instant, after a 30 ms stall.
        for i in 0..30u8 {
            assert!(sup.accept(&steer(&codec, 0.0, i % 16), 30 * MS).is_ok());
        }
    }

    #[test]
    fn timeouts_only_for_required_commands_and_resync_after() {
        let (codec, mut sup) = setup();
        assert!(!sup.check_timeouts(1_000 * MS).any());
        sup.set_required(CommandKind::Steer, true, 1_000 * MS);
        assert!(!sup.check_timeouts(1_010 * MS).any());
        let t = sup.check_timeouts(1_011 * MS);
        assert!(t.contains(CommandKind::Steer) && !t.contains(CommandKind::Abar));
        assert!(
            sup.take_window_faults()
                .contains(FaultBits::COMMAND_TIMEOUT)
        );

        assert!(sup.accept(&steer(&codec, 0.0, 3), 1_012 * MS).is_ok());
        assert!(!sup.check_timeouts(1_013 * MS).any());
        // 11 ms of silence, then a frame with an unrelated counter: resynchronised.
        assert!(sup.check_timeouts(1_024 * MS).contains(CommandKind::Steer));
        assert!(sup.accept(&steer(&codec, 0.0, 12), 1_025 * MS).is_ok());
        assert_eq!(sup.counts().timeouts(CommandKind::Steer), 2);

        // Not required: reported but not raised.
        let ctrl = codec.encode(&PlantCtrl {
            run: crate::can::RunCommand::Run,
            speed_setpoint: 10.0,
            bar_mode: crate::can::BarMode::Passive,
        });
        assert!(sup.accept(&ctrl, 2_000 * MS).is_ok());
        sup.set_required(CommandKind::Steer, false, 2_000 * MS);
        sup.take_window_faults();
        assert!(sup.check_timeouts(3_001 * MS).contains(CommandKind::Ctrl));
        assert!(sup.take_window_faults().is_empty());
    }

    #[test]
    fn time_going_backwards_does_not_panic() {
        let (codec, mut sup) = setup();
        assert!(sup.accept(&steer(&codec, 0.0, 0), 10 * MS).is_ok());
        // Far enough back to look like a burst: dropped as a flood, which is fine.
        let _ = sup.accept(&steer(&codec, 0.0, 1), 0);
        assert!(!sup.check_timeouts(0).any());
        let _ = sup.accept(&steer(&codec, 0.0, 2), u64::MAX);
        let _ = sup.check_timeouts(u64::MAX);
    }
}
