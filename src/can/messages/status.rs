//! PLANT_STATUS: the plant's health, every 100 ms.

use std::time::Duration;

use crate::can::codec::{DecodeError, MessageLayout, Sig, can_message};
use crate::can::dbc::{Database, DbcError};
use crate::can::faults::FaultBits;
use crate::can::frame::Frame;

/// The plant's run state (DBC: `Mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlantMode {
    /// Not started, or reset (raw 0).
    Idle,
    /// Stepping in real time (raw 1).
    Running,
    /// Frozen by a Pause command (raw 2).
    Paused,
    /// Stopped by a fault such as rollover or a non-finite state (raw 3).
    Faulted,
}

const MODES: [(i64, &str); 4] = [(0, "Idle"), (1, "Running"), (2, "Paused"), (3, "Faulted")];

impl PlantMode {
    fn raw(self) -> i64 {
        match self {
            Self::Idle => 0,
            Self::Running => 1,
            Self::Paused => 2,
            Self::Faulted => 3,
        }
    }

    fn from_raw(raw: i64) -> Option<Self> {
        match raw {
            0 => Some(Self::Idle),
            1 => Some(Self::Running),
            2 => Some(Self::Paused),
            3 => Some(Self::Faulted),
            _ => None,
        }
    }
}

/// `PLANT_STATUS`: counts and faults of the window since the previous status frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantStatus {
    /// Loop ticks since start; the wire carries it modulo 2^24 (the signal's width), so a
    /// decoded value is that remainder.
    pub tick_counter: u64,
    /// Ticks in the window that started more than a period late (saturates at 255 on the wire).
    pub overrun_count: u32,
    /// Worst wake-up lateness in the window (1 us steps, saturates at 65.535 ms on the wire).
    pub worst_lateness: Duration,
    /// Run state.
    pub mode: PlantMode,
    /// Faults raised during the window.
    pub faults: FaultBits,
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct PlantStatusLayout {
    pub(crate) msg: MessageLayout,
    tick: Sig,
    overruns: Sig,
    lateness_us: Sig,
    mode: Sig,
    faults: [(FaultBits, Sig); FaultBits::NAMED.len()],
}

impl PlantStatusLayout {
    const NAME: &'static str = "PLANT_STATUS";

    pub(crate) fn load(db: &Database) -> Result<Self, DbcError> {
        let (msg, def) = MessageLayout::load(db, Self::NAME, false)?;
        let tick = Sig::load(def, "TickCounter")?;
        let tick_layout = tick.layout();
        if tick_layout.is_signed() || tick_layout.factor() != 1.0 || tick_layout.offset() != 0.0 {
            return Err(DbcError::WrongShape {
                message: Self::NAME.to_owned(),
                what: "TickCounter must be an unsigned integer (1,0)".to_owned(),
            });
        }
        let mut faults = [(FaultBits::NONE, tick); FaultBits::NAMED.len()];
        for (slot, (bit, name)) in faults.iter_mut().zip(FaultBits::NAMED) {
            *slot = (bit, Sig::load_integer(def, name, 1)?);
        }
        Ok(Self {
            msg,
            tick,
            overruns: Sig::load(def, "OverrunCount")?,
            lateness_us: Sig::load(def, "WorstLatenessUs")?,
            mode: Sig::load_enum(def, "Mode", 4, &MODES)?,
            faults,
        })
    }

    pub(crate) fn encode(&self, m: &PlantStatus) -> Frame {
        let mut d = [0u8; 8];
        // The tick counter wraps (receivers compute differences); everything else saturates.
        self.tick.write_raw(&mut d, m.tick_counter as i64);
        self.overruns.write(&mut d, f64::from(m.overrun_count));
        self.lateness_us
            .write(&mut d, m.worst_lateness.as_nanos() as f64 / 1e3);
        self.mode.write_raw(&mut d, m.mode.raw());
        for (bit, sig) in &self.faults {
            sig.write_raw(&mut d, i64::from(m.faults.contains(*bit)));
        }
        self.msg.seal(d, 0)
    }

    pub(crate) fn decode(&self, frame: &Frame) -> Result<PlantStatus, DecodeError> {
        let d = self.msg.open(frame)?;
        let raw = self.mode.read_raw(Self::NAME, &d)?;
        let mode = PlantMode::from_raw(raw).ok_or_else(|| self.mode.unknown(Self::NAME, raw))?;
        let mut faults = FaultBits::NONE;
        for (bit, sig) in &self.faults {
            if sig.layout().get_raw(&d) != 0 {
                faults |= *bit;
            }
        }
        let lateness_us = self.lateness_us.read(Self::NAME, &d)?;
        Ok(PlantStatus {
            tick_counter: self.tick.layout().get_raw(&d) as u64,
            overrun_count: self.overruns.read(Self::NAME, &d)? as u32,
            // Range-checked above, so finite; `as` saturates should a DBC allow negatives.
            worst_lateness: Duration::from_nanos((lateness_us * 1e3).round() as u64),
            mode,
            faults,
        })
    }
}

can_message!(PlantStatus, "PLANT_STATUS", plant_status);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::codec::Codec;

    #[test]
    fn status_round_trip_wraps_tick_and_saturates_counts() {
        let c = Codec::embedded().unwrap();
        let m = PlantStatus {
            tick_counter: (1 << 24) + 5,
            overrun_count: 1000,
            worst_lateness: Duration::from_micros(1234),
            mode: PlantMode::Running,
            faults: FaultBits::BAD_CHECKSUM | FaultBits::NON_FINITE_STATE,
        };
        let f = c.encode(&m);
        let back: PlantStatus = c.decode(&f).unwrap();
        assert_eq!(back.tick_counter, 5);
        assert_eq!(back.overrun_count, 255);
        assert_eq!(back.worst_lateness, Duration::from_micros(1234));
        assert_eq!(back.mode, PlantMode::Running);
        assert_eq!(back.faults, m.faults);
        // NonFiniteState is the top bit of byte 7, BadChecksum bit 53 = bit 5 of byte 6.
        assert_eq!(f.data()[7] & 0x80, 0x80);
        assert_eq!(f.data()[6], 0x21);

        let late = c.encode(&PlantStatus {
            worst_lateness: Duration::from_secs(1),
            ..m
        });
        let back: PlantStatus = c.decode(&late).unwrap();
        assert_eq!(back.worst_lateness, Duration::from_micros(65535));
    }
}
