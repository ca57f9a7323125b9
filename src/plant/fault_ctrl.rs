//! FAULT_CTRL (0x110 in `dbc/rollplant.dbc`): the faults of [`super::inject`] set over the bus,
//! for a plant that another process runs. The plant takes them only when started with
//! `--allow-fault-injection`; otherwise it refuses and counts every FAULT_CTRL frame.
//!
//! A frame works on one of [`REMOTE_SLOTS`] slots and is one of two pages (the `Page`
//! multiplexor): `What` sets the slot's fault (`Kind`, `Target`, `Value`; Kind 0 clears the
//! slot, ending its fault now), `When` schedules it over model time `[Start, Start + Duration)`
//! (Duration 0: until cleared). The window is in model time, as a suite's: deterministic
//! whatever the bus delays, and sent before PLANT_CTRL's Run it applies from the run's first
//! step. A reset restarts model time and keeps the slots.
//!
//! `Target` is the CAN identifier (11-bit) of an output message or of one of the profile's
//! restbus messages (the outputs first if both had it) for the message faults, the
//! output quantity's number ([`Output::index`], the catalogue order of `rollplant bus
//! quantities`) for the signal faults, and 0 otherwise. `Value` (IEEE float32) is in the unit
//! a suite file gives it: the signal's bus unit, ms, N m, s, a factor or a checksum byte. Byte 7
//! of a When frame is a checksum fault's frame count (0: every frame of the window); a nonzero
//! count for another kind of fault is refused. It is no signal of the DBC, so that a When frame
//! encodes as before (cantools wants every signal of a page) with it 0.

use super::inject::{Fault, FaultError, FaultKind, REMOTE_SLOTS, Scheduled, Target, TargetKind};
use crate::bus::BusProfile;
use crate::bus::quantity::Output;
use crate::can::{CanId, Frame};

/// FAULT_CTRL's identifier (standard).
pub const FAULT_CTRL_ID: u16 = 0x110;

/// Largest Start or Duration, ms (24 bits).
pub const MAX_TIME_MS: u32 = (1 << 24) - 1;

/// FAULT_CTRL's identifier as a [`CanId`].
pub fn fault_ctrl_id() -> CanId {
    CanId::standard(FAULT_CTRL_ID).expect("0x110 is an 11-bit identifier")
}

/// Whether `profile` leaves FAULT_CTRL's identifier free (a vehicle database may use it for one
/// of the messages the plant reads or sends; then the plant takes no faults over the bus).
pub fn fault_ctrl_free(profile: &BusProfile) -> bool {
    let id = fault_ctrl_id();
    !profile
        .inputs()
        .iter()
        .chain(profile.outputs())
        .any(|m| m.id() == id)
}

/// One FAULT_CTRL frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaultCtrl {
    /// Empties a slot (page What, Kind 0).
    Clear {
        /// The slot.
        slot: usize,
    },
    /// Sets a slot's fault (page What), not yet scheduled.
    Set {
        /// The slot.
        slot: usize,
        /// The kind of fault.
        kind: FaultKind,
        /// Its target, as the frame carries it (see the module's documentation).
        target: u16,
        /// Its value.
        value: f32,
    },
    /// Schedules a slot's fault (page When, Count 0).
    Schedule {
        /// The slot.
        slot: usize,
        /// Start, ms of model time.
        start_ms: u32,
        /// Length, ms (0: until cleared).
        duration_ms: u32,
    },
    /// Schedules a slot's checksum fault for its first `count` frames (page When, Count
    /// 1-255).
    ScheduleCounted {
        /// The slot.
        slot: usize,
        /// Start, ms of model time.
        start_ms: u32,
        /// Length, ms (0: until cleared).
        duration_ms: u32,
        /// Frames corrupted (1-255).
        count: u8,
    },
}

/// Why a FAULT_CTRL frame is not taken.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum FaultCtrlError {
    /// Not 8 data bytes.
    #[error("it has {0} data bytes, not 8")]
    WrongLength(usize),
    /// A CAN FD frame: FAULT_CTRL is a classic frame.
    #[error("it is a CAN FD frame; FAULT_CTRL is a classic CAN frame of 8 data bytes")]
    Fd,
    /// A Kind with no fault.
    #[error("Kind {0} is no fault kind")]
    UnknownKind(u8),
    /// The Target names no output message or quantity of this plant.
    #[error("Target {0} is no output of this plant for that kind")]
    UnknownTarget(u16),
    /// The fault is not valid (a value out of range, an unprotected message...).
    #[error(transparent)]
    Fault(#[from] FaultError),
    /// The slot cannot take it.
    #[error(transparent)]
    Slot(#[from] super::inject::SlotError),
}

fn u24(b: &[u8]) -> u32 {
    u32::from_le_bytes([b[0], b[1], b[2], 0])
}

impl FaultCtrl {
    /// Reads a FAULT_CTRL frame's data bytes.
    pub fn decode(frame: &Frame) -> Result<Self, FaultCtrlError> {
        let d = frame.data();
        if frame.is_fd() {
            return Err(FaultCtrlError::Fd);
        }
        if d.len() != 8 {
            return Err(FaultCtrlError::WrongLength(d.len()));
        }
        let slot = usize::from(d[0] & 0x07);
        Ok(if d[0] & 0x08 == 0 {
            match d[1] {
                0 => Self::Clear { slot },
                code => Self::Set {
                    slot,
                    kind: FaultKind::from_code(code).ok_or(FaultCtrlError::UnknownKind(code))?,
                    target: u16::from_le_bytes([d[2], d[3]]),
                    value: f32::from_le_bytes([d[4], d[5], d[6], d[7]]),
                },
            }
        } else {
            let (start_ms, duration_ms) = (u24(&d[1..4]), u24(&d[4..7]));
            match d[7] {
                0 => Self::Schedule {
                    slot,
                    start_ms,
                    duration_ms,
                },
                count => Self::ScheduleCounted {
                    slot,
                    start_ms,
                    duration_ms,
                    count,
                },
            }
        })
    }

    /// The frame.
    pub fn encode(&self) -> Frame {
        let mut d = [0u8; 8];
        match *self {
            Self::Clear { slot } => d[0] = slot as u8 & 0x07,
            Self::Set {
                slot,
                kind,
                target,
                value,
            } => {
                d[0] = slot as u8 & 0x07;
                d[1] = kind.code();
                d[2..4].copy_from_slice(&target.to_le_bytes());
                d[4..8].copy_from_slice(&value.to_le_bytes());
            }
            Self::Schedule {
                slot,
                start_ms,
                duration_ms,
            } => {
                d[0] = slot as u8 & 0x07 | 0x08;
                d[1..4].copy_from_slice(&start_ms.min(MAX_TIME_MS).to_le_bytes()[..3]);
                d[4..7].copy_from_slice(&duration_ms.min(MAX_TIME_MS).to_le_bytes()[..3]);
            }
            Self::ScheduleCounted {
                slot,
                start_ms,
                duration_ms,
                count,
            } => {
                d[0] = slot as u8 & 0x07 | 0x08;
                d[1..4].copy_from_slice(&start_ms.min(MAX_TIME_MS).to_le_bytes()[..3]);
                d[4..7].copy_from_slice(&duration_ms.min(MAX_TIME_MS).to_le_bytes()[..3]);
                d[7] = count;
            }
        }
        Frame::classic(fault_ctrl_id(), &d).expect("8 bytes make a classic frame")
    }

    /// The two frames that set slot `slot` to `s` (its window on a `dt` s step): What, then
    /// When. Fails for a message fault on an extended-ID output (Target has 16 bits).
    pub fn for_scheduled(
        slot: usize,
        s: &Scheduled,
        profile: &BusProfile,
        dt: f64,
    ) -> anyhow::Result<[Self; 2]> {
        let (kind, target, value) = s.fault.parts();
        let target = match target {
            Target::Message(k) => {
                let m = profile
                    .sent_message(k)
                    .ok_or_else(|| anyhow::anyhow!("the plant sends no message {k}"))?;
                if m.id.is_extended() {
                    anyhow::bail!(
                        "FAULT_CTRL cannot name {}: its identifier {} is extended",
                        m.name,
                        m.id
                    );
                }
                if profile.sent_message_with_id(m.id) != Some(k) {
                    anyhow::bail!(
                        "FAULT_CTRL cannot name {}: its identifier {} is an output's too",
                        m.name,
                        m.id
                    );
                }
                m.id.raw() as u16
            }
            Target::Signal(q) => q.index() as u16,
            Target::Nothing => 0,
        };
        let ms =
            |step: u64| ((step as f64 * dt * 1e3).round() as u64).min(MAX_TIME_MS.into()) as u32;
        Ok([
            Self::Set {
                slot,
                kind,
                target,
                value: if value.is_nan() { 0.0 } else { value as f32 },
            },
            match s.fault.count() {
                0 => Self::Schedule {
                    slot,
                    start_ms: ms(s.from_step),
                    duration_ms: ms(s.to_step - s.from_step).max(1),
                },
                count => Self::ScheduleCounted {
                    slot,
                    start_ms: ms(s.from_step),
                    duration_ms: ms(s.to_step - s.from_step).max(1),
                    count,
                },
            },
        ])
    }

    /// The fault a Set frame gives on `profile`: its target resolved, its value checked (against
    /// the plant's step `dt_s`, s, too).
    pub fn fault(
        kind: FaultKind,
        target: u16,
        value: f32,
        profile: &BusProfile,
        dt_s: f64,
    ) -> Result<Fault, FaultCtrlError> {
        let unknown = FaultCtrlError::UnknownTarget(target);
        let resolved = match kind.target() {
            TargetKind::Message | TargetKind::ProtectedMessage => {
                let id = CanId::standard(target).ok_or(unknown)?;
                Target::Message(profile.sent_message_with_id(id).ok_or(unknown)?)
            }
            TargetKind::Signal => {
                Target::Signal(*Output::ALL.get(usize::from(target)).ok_or(unknown)?)
            }
            TargetKind::Nothing => Target::Nothing,
        };
        Ok(kind.build(resolved, f64::from(value), profile, dt_s)?)
    }
}

/// Every quantity with its number, name, unit and range, inputs then outputs, and the kinds of
/// fault with their FAULT_CTRL codes: `rollplant bus quantities`.
pub fn catalogue_text() -> String {
    let mut t = String::from("inputs (ECU to plant)\n");
    let row = |n: usize, name: &str, unit: &str, (lo, hi): (f64, f64)| {
        format!("  {n:>2}  {name:<28} {unit:<6} [{lo}, {hi}]\n")
    };
    for q in crate::bus::quantity::Input::ALL {
        t += &row(q.index(), q.name(), q.unit(), q.range());
    }
    t += "outputs (plant to ECU; the number is FAULT_CTRL's Target for a signal fault)\n";
    for q in Output::ALL {
        t += &row(q.index(), q.name(), q.unit(), q.range());
    }
    t += "fault kinds (FAULT_CTRL's Kind; 0 clears a slot)\n";
    for k in FaultKind::ALL {
        let target = match k.target() {
            TargetKind::Message => "an output or restbus message (Target: its CAN ID)",
            TargetKind::ProtectedMessage => {
                "a protected output or restbus message (Target: its CAN ID)"
            }
            TargetKind::Signal => "an output quantity (Target: its number)",
            TargetKind::Nothing => "the plant (Target: 0)",
        };
        t += &format!("  {:>2}  {:<16} on {target}\n", k.code(), k.name());
    }
    t
}

const _: () = assert!(REMOTE_SLOTS == 8, "Slot has 3 bits");

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::dbc::EMBEDDED_DBC;

    fn profile() -> BusProfile {
        crate::bus::BusProfile::load(None).unwrap()
    }

    #[test]
    fn frames_round_trip() {
        for c in [
            FaultCtrl::Clear { slot: 3 },
            FaultCtrl::Set {
                slot: 7,
                kind: FaultKind::Bias,
                target: 0,
                value: 2.5,
            },
            FaultCtrl::Schedule {
                slot: 1,
                start_ms: 1000,
                duration_ms: MAX_TIME_MS,
            },
        ] {
            assert_eq!(FaultCtrl::decode(&c.encode()).unwrap(), c);
        }
    }

    /// The codec is the DBC's FAULT_CTRL: our own DBC decoder reads the frames it writes.
    #[test]
    fn the_codec_is_the_dbc_message() {
        let db = crate::can::dbc::Database::parse(EMBEDDED_DBC).unwrap();
        let m = db
            .messages()
            .iter()
            .find(|m| m.name() == "FAULT_CTRL")
            .unwrap();
        assert_eq!(m.id(), fault_ctrl_id());
        let read = |c: FaultCtrl| -> Vec<(String, f64)> {
            let f = c.encode();
            m.signals()
                .iter()
                .enumerate()
                .filter(|(i, _)| m.is_present(*i, f.data()))
                .map(|(_, s)| (s.name().to_owned(), s.layout().get(f.data())))
                .collect()
        };
        let set = read(FaultCtrl::Set {
            slot: 5,
            kind: FaultKind::TorqueLag,
            target: 0x200,
            value: 0.125,
        });
        assert_eq!(
            set,
            [
                ("Slot".to_owned(), 5.0),
                ("Page".into(), 0.0),
                ("Kind".into(), 15.0),
                ("Target".into(), 512.0),
                ("Value".into(), 0.125),
            ]
        );
        let when = read(FaultCtrl::Schedule {
            slot: 2,
            start_ms: 1500,
            duration_ms: 200,
        });
        assert_eq!(when[1], ("Page".to_owned(), 1.0));
        assert!(
            (when[2].1 - 1.5).abs() < 1e-9 && (when[3].1 - 0.2).abs() < 1e-9,
            "{when:?}"
        );
    }

    /// The DBC's value table of Kind is [`FaultKind`]'s: the same codes, the same names.
    #[test]
    fn the_dbc_names_every_fault_kind() {
        let db = crate::can::dbc::Database::parse(EMBEDDED_DBC).unwrap();
        let kind = db.message("FAULT_CTRL").unwrap().signal("Kind").unwrap();
        let snake = |camel: &str| {
            camel
                .chars()
                .enumerate()
                .fold(String::new(), |mut s, (i, c)| {
                    if c.is_uppercase() && i > 0 {
                        s.push('_');
                    }
                    s.push(c.to_ascii_lowercase());
                    s
                })
        };
        let table: Vec<(i64, String)> = kind.value_names().to_vec();
        assert_eq!(table[0], (0, "Clear".to_owned()));
        assert_eq!(table.len(), FaultKind::ALL.len() + 1);
        for (code, name) in &table[1..] {
            let k = FaultKind::from_code(*code as u8).unwrap_or_else(|| panic!("code {code}"));
            assert_eq!(snake(name), k.name(), "code {code}");
        }
    }

    #[test]
    fn a_suite_fault_goes_over_the_bus_and_back() {
        let p = profile();
        let k = p
            .outputs()
            .iter()
            .position(|m| m.name() == "ROLL_STATE")
            .unwrap();
        for fault in [
            Fault::Drop(k),
            Fault::WrongChecksum(k),
            Fault::Signal(
                Output::RollAngle,
                crate::plant::inject::SignalFault::Bias(2.0),
            ),
            Fault::Torque(crate::plant::inject::TorqueFault::Lag(0.25)),
            Fault::Latency(20),
            Fault::SteeringLost,
        ] {
            let s = Scheduled {
                fault,
                from_step: 1000,
                to_step: 1200,
            };
            let [set, when] = FaultCtrl::for_scheduled(4, &s, &p, 0.001).unwrap();
            let FaultCtrl::Set {
                kind,
                target,
                value,
                ..
            } = FaultCtrl::decode(&set.encode()).unwrap()
            else {
                panic!("not a Set: {set:?}");
            };
            assert_eq!(
                FaultCtrl::fault(kind, target, value, &p, 0.001).unwrap(),
                fault
            );
            assert_eq!(
                when,
                FaultCtrl::Schedule {
                    slot: 4,
                    start_ms: 1000,
                    duration_ms: 200
                }
            );
        }
    }

    #[test]
    fn bad_frames_are_errors() {
        let p = profile();
        let mut d = FaultCtrl::Clear { slot: 0 }.encode().data().to_vec();
        d[1] = 99;
        let f = Frame::classic(fault_ctrl_id(), &d).unwrap();
        assert_eq!(FaultCtrl::decode(&f), Err(FaultCtrlError::UnknownKind(99)));
        let short = Frame::classic(fault_ctrl_id(), &d[..4]).unwrap();
        assert_eq!(
            FaultCtrl::decode(&short),
            Err(FaultCtrlError::WrongLength(4))
        );
        assert_eq!(
            FaultCtrl::fault(FaultKind::Drop, 0x7FF, 0.0, &p, 0.001),
            Err(FaultCtrlError::UnknownTarget(0x7FF))
        );
        assert!(matches!(
            FaultCtrl::fault(FaultKind::Latency, 0, 900.0, &p, 0.001),
            Err(FaultCtrlError::Fault(FaultError::OutOfRange { .. }))
        ));
        assert!(fault_ctrl_free(&p));
    }
}
