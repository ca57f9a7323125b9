//! Messages the plant publishes: ROLL_STATE, WHEEL_LOADS, MOTION, POSITION, BAR_STATE.

use super::KMH_PER_MPS;
use crate::can::codec::{DecodeError, MessageLayout, Sig, can_message};
use crate::can::dbc::{Database, DbcError};
use crate::can::frame::Frame;

/// `ROLL_STATE`: body roll (protected, every 1 ms).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RollState {
    /// Roll angle, rad, positive right side down (DBC: `RollAngle`, deg).
    pub roll_angle: f64,
    /// Roll rate, rad/s (DBC: `RollRate`, deg/s).
    pub roll_rate: f64,
    /// Lateral acceleration at the centre of gravity, m/s^2, positive to the left.
    pub lateral_accel: f64,
    /// Alive counter; only the low 4 bits go on the wire.
    pub counter: u8,
    /// Counter of the last STEER_CMD the plant had accepted when it computed this frame (DBC:
    /// `SteerCounterEcho`); only the low 4 bits go on the wire. An ECU matches it against the
    /// counters it sent to time the round trip.
    pub steer_echo: u8,
}

/// `WHEEL_LOADS`: vertical tyre loads, N (every 2 ms).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WheelLoads {
    /// Front left, N.
    pub front_left: f64,
    /// Front right, N.
    pub front_right: f64,
    /// Rear left, N.
    pub rear_left: f64,
    /// Rear right, N.
    pub rear_right: f64,
}

/// `MOTION`: speed, sideslip, yaw rate and pitch (every 10 ms).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    /// Speed over ground, m/s (DBC: `Speed`, km/h).
    pub speed: f64,
    /// Sideslip angle at the centre of gravity, rad (DBC: `SideslipAngle`, deg).
    pub sideslip: f64,
    /// Yaw rate, rad/s, positive to the left (DBC: `YawRate`, deg/s).
    pub yaw_rate: f64,
    /// Pitch angle, rad, positive nose down (DBC: `PitchAngle`, deg).
    pub pitch: f64,
}

/// `POSITION`: centre of gravity in the ground frame, m (every 10 ms).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Position {
    /// X, m (forward at the start).
    pub x: f64,
    /// Y, m (left at the start).
    pub y: f64,
}

/// `BAR_STATE`: anti-roll bar forces and axle load transfer (every 10 ms).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BarState {
    /// Front drop-link force, N, positive pushing the left side up.
    pub force_front: f64,
    /// Rear drop-link force, N, positive pushing the left side up.
    pub force_rear: f64,
    /// Front load transfer ratio, (left - right) / (left + right), in -1..1.
    pub load_transfer_front: f64,
    /// Rear load transfer ratio, (left - right) / (left + right), in -1..1.
    pub load_transfer_rear: f64,
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct RollStateLayout {
    pub(crate) msg: MessageLayout,
    angle: Sig,
    rate: Sig,
    accel: Sig,
    echo: Sig,
}

impl RollStateLayout {
    const NAME: &'static str = "ROLL_STATE";

    pub(crate) fn load(db: &Database) -> Result<Self, DbcError> {
        let (msg, def) = MessageLayout::load(db, Self::NAME, true)?;
        Ok(Self {
            msg,
            angle: Sig::load(def, "RollAngle")?,
            rate: Sig::load(def, "RollRate")?,
            accel: Sig::load(def, "LateralAccel")?,
            echo: Sig::load_integer(def, "SteerCounterEcho", 4)?,
        })
    }

    pub(crate) fn encode(&self, m: &RollState) -> Frame {
        let mut d = [0u8; 8];
        self.angle.write(&mut d, m.roll_angle.to_degrees());
        self.rate.write(&mut d, m.roll_rate.to_degrees());
        self.accel.write(&mut d, m.lateral_accel);
        self.echo.write_raw(&mut d, i64::from(m.steer_echo & 0x0F));
        self.msg.seal(d, m.counter)
    }

    pub(crate) fn decode(&self, frame: &Frame) -> Result<RollState, DecodeError> {
        let d = self.msg.open(frame)?;
        Ok(RollState {
            roll_angle: self.angle.read(Self::NAME, &d)?.to_radians(),
            roll_rate: self.rate.read(Self::NAME, &d)?.to_radians(),
            lateral_accel: self.accel.read(Self::NAME, &d)?,
            counter: self.msg.counter_of(&d),
            steer_echo: self.echo.layout().get_raw(&d) as u8,
        })
    }
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct WheelLoadsLayout {
    pub(crate) msg: MessageLayout,
    fl: Sig,
    fr: Sig,
    rl: Sig,
    rr: Sig,
}

impl WheelLoadsLayout {
    const NAME: &'static str = "WHEEL_LOADS";

    pub(crate) fn load(db: &Database) -> Result<Self, DbcError> {
        let (msg, def) = MessageLayout::load(db, Self::NAME, false)?;
        Ok(Self {
            msg,
            fl: Sig::load(def, "WheelLoadFL")?,
            fr: Sig::load(def, "WheelLoadFR")?,
            rl: Sig::load(def, "WheelLoadRL")?,
            rr: Sig::load(def, "WheelLoadRR")?,
        })
    }

    pub(crate) fn encode(&self, m: &WheelLoads) -> Frame {
        let mut d = [0u8; 8];
        self.fl.write(&mut d, m.front_left);
        self.fr.write(&mut d, m.front_right);
        self.rl.write(&mut d, m.rear_left);
        self.rr.write(&mut d, m.rear_right);
        self.msg.seal(d, 0)
    }

    pub(crate) fn decode(&self, frame: &Frame) -> Result<WheelLoads, DecodeError> {
        let d = self.msg.open(frame)?;
        Ok(WheelLoads {
            front_left: self.fl.read(Self::NAME, &d)?,
            front_right: self.fr.read(Self::NAME, &d)?,
            rear_left: self.rl.read(Self::NAME, &d)?,
            rear_right: self.rr.read(Self::NAME, &d)?,
        })
    }
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct MotionLayout {
    pub(crate) msg: MessageLayout,
    speed: Sig,
    sideslip: Sig,
    yaw_rate: Sig,
    pitch: Sig,
}

impl MotionLayout {
    const NAME: &'static str = "MOTION";

    pub(crate) fn load(db: &Database) -> Result<Self, DbcError> {
        let (msg, def) = MessageLayout::load(db, Self::NAME, false)?;
        Ok(Self {
            msg,
            speed: Sig::load(def, "Speed")?,
            sideslip: Sig::load(def, "SideslipAngle")?,
            yaw_rate: Sig::load(def, "YawRate")?,
            pitch: Sig::load(def, "PitchAngle")?,
        })
    }

    pub(crate) fn encode(&self, m: &Motion) -> Frame {
        let mut d = [0u8; 8];
        self.speed.write(&mut d, m.speed * KMH_PER_MPS);
        self.sideslip.write(&mut d, m.sideslip.to_degrees());
        self.yaw_rate.write(&mut d, m.yaw_rate.to_degrees());
        self.pitch.write(&mut d, m.pitch.to_degrees());
        self.msg.seal(d, 0)
    }

    pub(crate) fn decode(&self, frame: &Frame) -> Result<Motion, DecodeError> {
        let d = self.msg.open(frame)?;
        Ok(Motion {
            speed: self.speed.read(Self::NAME, &d)? / KMH_PER_MPS,
            sideslip: self.sideslip.read(Self::NAME, &d)?.to_radians(),
            yaw_rate: self.yaw_rate.read(Self::NAME, &d)?.to_radians(),
            pitch: self.pitch.read(Self::NAME, &d)?.to_radians(),
        })
    }
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct PositionLayout {
    pub(crate) msg: MessageLayout,
    x: Sig,
    y: Sig,
}

impl PositionLayout {
    const NAME: &'static str = "POSITION";

    pub(crate) fn load(db: &Database) -> Result<Self, DbcError> {
        let (msg, def) = MessageLayout::load(db, Self::NAME, false)?;
        Ok(Self {
            msg,
            x: Sig::load(def, "PositionX")?,
            y: Sig::load(def, "PositionY")?,
        })
    }

    pub(crate) fn encode(&self, m: &Position) -> Frame {
        let mut d = [0u8; 8];
        self.x.write(&mut d, m.x);
        self.y.write(&mut d, m.y);
        self.msg.seal(d, 0)
    }

    pub(crate) fn decode(&self, frame: &Frame) -> Result<Position, DecodeError> {
        let d = self.msg.open(frame)?;
        Ok(Position {
            x: self.x.read(Self::NAME, &d)?,
            y: self.y.read(Self::NAME, &d)?,
        })
    }
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct BarStateLayout {
    pub(crate) msg: MessageLayout,
    force_front: Sig,
    force_rear: Sig,
    ltr_front: Sig,
    ltr_rear: Sig,
}

impl BarStateLayout {
    const NAME: &'static str = "BAR_STATE";

    pub(crate) fn load(db: &Database) -> Result<Self, DbcError> {
        let (msg, def) = MessageLayout::load(db, Self::NAME, false)?;
        Ok(Self {
            msg,
            force_front: Sig::load(def, "BarForceFront")?,
            force_rear: Sig::load(def, "BarForceRear")?,
            ltr_front: Sig::load(def, "LoadTransferFront")?,
            ltr_rear: Sig::load(def, "LoadTransferRear")?,
        })
    }

    pub(crate) fn encode(&self, m: &BarState) -> Frame {
        let mut d = [0u8; 8];
        self.force_front.write(&mut d, m.force_front);
        self.force_rear.write(&mut d, m.force_rear);
        self.ltr_front.write(&mut d, m.load_transfer_front);
        self.ltr_rear.write(&mut d, m.load_transfer_rear);
        self.msg.seal(d, 0)
    }

    pub(crate) fn decode(&self, frame: &Frame) -> Result<BarState, DecodeError> {
        let d = self.msg.open(frame)?;
        Ok(BarState {
            force_front: self.force_front.read(Self::NAME, &d)?,
            force_rear: self.force_rear.read(Self::NAME, &d)?,
            load_transfer_front: self.ltr_front.read(Self::NAME, &d)?,
            load_transfer_rear: self.ltr_rear.read(Self::NAME, &d)?,
        })
    }
}

can_message!(RollState, "ROLL_STATE", roll_state);
can_message!(WheelLoads, "WHEEL_LOADS", wheel_loads);
can_message!(Motion, "MOTION", motion);
can_message!(Position, "POSITION", position);
can_message!(BarState, "BAR_STATE", bar_state);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::codec::Codec;

    #[test]
    fn outputs_round_trip_within_half_a_step() {
        let c = Codec::embedded().unwrap();
        let roll = RollState {
            roll_angle: 3.21f64.to_radians(),
            roll_rate: -12.3f64.to_radians(),
            lateral_accel: 6.543,
            counter: 15,
            steer_echo: 9,
        };
        let back: RollState = c.decode(&c.encode(&roll)).unwrap();
        assert!((back.roll_angle - roll.roll_angle).abs() <= 0.0025f64.to_radians());
        assert!((back.roll_rate - roll.roll_rate).abs() <= 0.005f64.to_radians());
        assert!((back.lateral_accel - roll.lateral_accel).abs() <= 0.0005);
        assert_eq!(back.counter, 15);
        assert_eq!(back.steer_echo, 9);

        let motion = Motion {
            speed: 27.0,
            sideslip: -0.02,
            yaw_rate: 0.3,
            pitch: 0.01,
        };
        let back: Motion = c.decode(&c.encode(&motion)).unwrap();
        assert!((back.speed - motion.speed).abs() <= 0.005 / 3.6);
        assert!((back.pitch - motion.pitch).abs() <= 0.0005f64.to_radians());

        let pos = Position {
            x: 123_456.789,
            y: -2_000_000.0,
        };
        let back: Position = c.decode(&c.encode(&pos)).unwrap();
        assert!((back.x - pos.x).abs() <= 0.0005);
        assert!((back.y - pos.y).abs() <= 0.0005);
    }

    #[test]
    fn load_transfer_beyond_one_is_rejected_on_decode() {
        let c = Codec::embedded().unwrap();
        let f = c.encode(&BarState {
            force_front: 100.0,
            force_rear: -100.0,
            load_transfer_front: 1.2,
            load_transfer_rear: 0.0,
        });
        assert!(matches!(
            c.decode::<BarState>(&f),
            Err(DecodeError::OutOfRange {
                signal: "LoadTransferFront",
                ..
            })
        ));
    }

    #[test]
    fn negative_wheel_load_saturates_to_zero() {
        let c = Codec::embedded().unwrap();
        let f = c.encode(&WheelLoads {
            front_left: -50.0,
            front_right: 1e9,
            rear_left: 4000.25,
            rear_right: f64::NAN,
        });
        let back: WheelLoads = c.decode(&f).unwrap();
        assert_eq!(back.front_left, 0.0);
        assert_eq!(back.front_right, 32767.5);
        assert_eq!(back.rear_left, 4000.0);
        assert_eq!(back.rear_right, 0.0);
    }
}
