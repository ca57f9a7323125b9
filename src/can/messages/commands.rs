//! Messages from the ECU to the plant: STEER_CMD, ABAR_CMD, PLANT_CTRL.

use super::KMH_PER_MPS;
use crate::can::codec::{DecodeError, MessageLayout, Sig, can_message};
use crate::can::dbc::{Database, DbcError};
use crate::can::frame::Frame;

/// `STEER_CMD`: the road-wheel angle the ECU asks for (protected, every 1 ms).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SteerCmd {
    /// Mean road-wheel angle, rad, positive to the left (DBC: `RoadWheelAngle`, deg).
    pub road_wheel_angle: f64,
    /// Alive counter; only the low 4 bits go on the wire.
    pub counter: u8,
}

/// `ABAR_CMD`: active anti-roll bar torques (protected, every 5 ms).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AbarCmd {
    /// Front bar actuator torque, N m (DBC: `BarTorqueFront`).
    pub bar_torque_front: f64,
    /// Rear bar actuator torque, N m (DBC: `BarTorqueRear`).
    pub bar_torque_rear: f64,
    /// Alive counter; only the low 4 bits go on the wire.
    pub counter: u8,
}

/// The run state the ECU asks for (DBC: `RunCommand`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunCommand {
    /// Freeze the model (raw 0).
    Pause,
    /// Step the model in real time (raw 1).
    Run,
    /// Return to the initial state and hold it until `Run` (raw 2).
    Reset,
}

/// Which anti-roll bars the plant simulates (DBC: `BarMode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BarMode {
    /// No bars (raw 0).
    None,
    /// Passive bar stiffness only (raw 1).
    Passive,
    /// Passive stiffness plus the torques of `ABAR_CMD` (raw 2).
    Active,
}

/// `PLANT_CTRL`: run state, speed set-point and bar mode (every 100 ms).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantCtrl {
    /// Requested run state.
    pub run: RunCommand,
    /// Longitudinal speed set-point, m/s (DBC: `SpeedSetpoint`, km/h).
    pub speed_setpoint: f64,
    /// Requested bar mode.
    pub bar_mode: BarMode,
}

const RUN_COMMANDS: [(i64, &str); 3] = [(0, "Pause"), (1, "Run"), (2, "Reset")];
const BAR_MODES: [(i64, &str); 3] = [(0, "None"), (1, "Passive"), (2, "Active")];

impl RunCommand {
    fn raw(self) -> i64 {
        match self {
            Self::Pause => 0,
            Self::Run => 1,
            Self::Reset => 2,
        }
    }

    fn from_raw(raw: i64) -> Option<Self> {
        match raw {
            0 => Some(Self::Pause),
            1 => Some(Self::Run),
            2 => Some(Self::Reset),
            _ => None,
        }
    }
}

impl BarMode {
    fn raw(self) -> i64 {
        match self {
            Self::None => 0,
            Self::Passive => 1,
            Self::Active => 2,
        }
    }

    fn from_raw(raw: i64) -> Option<Self> {
        match raw {
            0 => Some(Self::None),
            1 => Some(Self::Passive),
            2 => Some(Self::Active),
            _ => None,
        }
    }
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct SteerCmdLayout {
    pub(crate) msg: MessageLayout,
    angle: Sig,
}

impl SteerCmdLayout {
    const NAME: &'static str = "STEER_CMD";

    pub(crate) fn load(db: &Database) -> Result<Self, DbcError> {
        let (msg, def) = MessageLayout::load(db, Self::NAME, true)?;
        Ok(Self {
            msg,
            angle: Sig::load(def, "RoadWheelAngle")?,
        })
    }

    pub(crate) fn encode(&self, m: &SteerCmd) -> Frame {
        let mut d = [0u8; 8];
        self.angle.write(&mut d, m.road_wheel_angle.to_degrees());
        self.msg.seal(d, m.counter)
    }

    pub(crate) fn decode(&self, frame: &Frame) -> Result<SteerCmd, DecodeError> {
        self.read(&self.msg.open(frame)?)
    }

    /// Signals of bytes already checked by [`MessageLayout::open`].
    pub(crate) fn read(&self, d: &[u8; 8]) -> Result<SteerCmd, DecodeError> {
        Ok(SteerCmd {
            road_wheel_angle: self.angle.read(Self::NAME, d)?.to_radians(),
            counter: self.msg.counter_of(d),
        })
    }
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct AbarCmdLayout {
    pub(crate) msg: MessageLayout,
    front: Sig,
    rear: Sig,
}

impl AbarCmdLayout {
    const NAME: &'static str = "ABAR_CMD";

    pub(crate) fn load(db: &Database) -> Result<Self, DbcError> {
        let (msg, def) = MessageLayout::load(db, Self::NAME, true)?;
        Ok(Self {
            msg,
            front: Sig::load(def, "BarTorqueFront")?,
            rear: Sig::load(def, "BarTorqueRear")?,
        })
    }

    pub(crate) fn encode(&self, m: &AbarCmd) -> Frame {
        let mut d = [0u8; 8];
        self.front.write(&mut d, m.bar_torque_front);
        self.rear.write(&mut d, m.bar_torque_rear);
        self.msg.seal(d, m.counter)
    }

    pub(crate) fn decode(&self, frame: &Frame) -> Result<AbarCmd, DecodeError> {
        self.read(&self.msg.open(frame)?)
    }

    /// Signals of bytes already checked by [`MessageLayout::open`].
    pub(crate) fn read(&self, d: &[u8; 8]) -> Result<AbarCmd, DecodeError> {
        Ok(AbarCmd {
            bar_torque_front: self.front.read(Self::NAME, d)?,
            bar_torque_rear: self.rear.read(Self::NAME, d)?,
            counter: self.msg.counter_of(d),
        })
    }
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct PlantCtrlLayout {
    pub(crate) msg: MessageLayout,
    run: Sig,
    speed: Sig,
    bar_mode: Sig,
}

impl PlantCtrlLayout {
    const NAME: &'static str = "PLANT_CTRL";

    pub(crate) fn load(db: &Database) -> Result<Self, DbcError> {
        let (msg, def) = MessageLayout::load(db, Self::NAME, false)?;
        Ok(Self {
            msg,
            run: Sig::load_enum(def, "RunCommand", 4, &RUN_COMMANDS)?,
            speed: Sig::load(def, "SpeedSetpoint")?,
            bar_mode: Sig::load_enum(def, "BarMode", 4, &BAR_MODES)?,
        })
    }

    pub(crate) fn encode(&self, m: &PlantCtrl) -> Frame {
        let mut d = [0u8; 8];
        self.run.write_raw(&mut d, m.run.raw());
        self.speed.write(&mut d, m.speed_setpoint * KMH_PER_MPS);
        self.bar_mode.write_raw(&mut d, m.bar_mode.raw());
        self.msg.seal(d, 0)
    }

    pub(crate) fn decode(&self, frame: &Frame) -> Result<PlantCtrl, DecodeError> {
        self.read(&self.msg.open(frame)?)
    }

    /// Signals of bytes already checked by [`MessageLayout::open`].
    pub(crate) fn read(&self, d: &[u8; 8]) -> Result<PlantCtrl, DecodeError> {
        let raw = self.run.read_raw(Self::NAME, d)?;
        let run = RunCommand::from_raw(raw).ok_or_else(|| self.run.unknown(Self::NAME, raw))?;
        let raw = self.bar_mode.read_raw(Self::NAME, d)?;
        let bar_mode =
            BarMode::from_raw(raw).ok_or_else(|| self.bar_mode.unknown(Self::NAME, raw))?;
        Ok(PlantCtrl {
            run,
            speed_setpoint: self.speed.read(Self::NAME, d)? / KMH_PER_MPS,
            bar_mode,
        })
    }
}

can_message!(SteerCmd, "STEER_CMD", steer_cmd);
can_message!(AbarCmd, "ABAR_CMD", abar_cmd);
can_message!(PlantCtrl, "PLANT_CTRL", plant_ctrl);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::codec::Codec;

    fn codec() -> Codec {
        Codec::embedded().unwrap()
    }

    #[test]
    fn steer_cmd_round_trip_and_checksum() {
        let c = codec();
        let m = SteerCmd {
            road_wheel_angle: 10f64.to_radians(),
            counter: 1,
        };
        let f = c.encode(&m);
        assert_eq!(f.id(), 0x100);
        assert_eq!(f.len(), 8);
        // 10 deg / 0.001 = 10000 = 0x02710, counter 1 in byte 6.
        assert_eq!(&f.data()[..7], &[0x10, 0x27, 0x00, 0, 0, 0, 0x01]);
        assert_eq!(f.data()[7], crate::can::e2e::crc8_sae_j1850(&f.data()[..7]));
        let back: SteerCmd = c.decode(&f).unwrap();
        assert!((back.road_wheel_angle - m.road_wheel_angle).abs() < 1e-9);
        assert_eq!(back.counter, 1);
    }

    #[test]
    fn out_of_range_is_encodable_and_rejected_on_decode() {
        let c = codec();
        let f = c.encode(&SteerCmd {
            road_wheel_angle: 90f64.to_radians(),
            counter: 3,
        });
        match c.decode::<SteerCmd>(&f) {
            Err(DecodeError::OutOfRange { signal, value, .. }) => {
                assert_eq!(signal, "RoadWheelAngle");
                assert!((value - 90.0).abs() < 1e-9);
            }
            other => panic!("{other:?}"),
        }
        let f = c.encode(&AbarCmd {
            bar_torque_front: 0.0,
            bar_torque_rear: 5000.0,
            counter: 0,
        });
        assert!(matches!(
            c.decode::<AbarCmd>(&f),
            Err(DecodeError::OutOfRange {
                signal: "BarTorqueRear",
                ..
            })
        ));
    }

    #[test]
    fn plant_ctrl_enums_and_units() {
        let c = codec();
        let m = PlantCtrl {
            run: RunCommand::Reset,
            speed_setpoint: 100.0 / 3.6,
            bar_mode: BarMode::Active,
        };
        let f = c.encode(&m);
        assert_eq!(f.len(), 3);
        // 100 km/h / 0.01 = 10000 = 0x2710.
        assert_eq!(f.data(), &[0x22, 0x10, 0x27]);
        let back: PlantCtrl = c.decode(&f).unwrap();
        assert_eq!(back.run, RunCommand::Reset);
        assert_eq!(back.bar_mode, BarMode::Active);
        assert!((back.speed_setpoint - m.speed_setpoint).abs() < 1e-9);
        let bad = Frame::new(0x102, &[0x03, 0, 0]).unwrap();
        assert!(matches!(
            c.decode::<PlantCtrl>(&bad),
            Err(DecodeError::OutOfRange {
                signal: "RunCommand",
                ..
            })
        ));
    }

    #[test]
    fn wrong_id_dlc_and_checksum() {
        let c = codec();
        let good = c.encode(&SteerCmd {
            road_wheel_angle: 0.1,
            counter: 7,
        });
        let short = Frame::new(0x100, &good.data()[..7]).unwrap();
        assert!(matches!(
            c.decode::<SteerCmd>(&short),
            Err(DecodeError::WrongDlc { found: 7, .. })
        ));
        let mut bytes = [0u8; 8];
        bytes.copy_from_slice(good.data());
        bytes[0] ^= 0x01;
        let corrupt = Frame::new(0x100, &bytes).unwrap();
        assert!(matches!(
            c.decode::<SteerCmd>(&corrupt),
            Err(DecodeError::BadChecksum { .. })
        ));
        assert!(matches!(
            c.decode::<AbarCmd>(&good),
            Err(DecodeError::WrongId { found: 0x100, .. })
        ));
    }
}
