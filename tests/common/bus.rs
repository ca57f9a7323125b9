//! The default bus (hil-config/bus/rollplant.toml on dbc/rollplant.dbc) as tests speak it:
//! frames built from and read into plain values in bus units (deg, km/h, N), through the
//! library's generic codec.

use std::sync::Arc;

use rollplant::bus::quantity::{Input, InputValues, Output, OutputValues};
use rollplant::bus::{BusProfile, FaultBits};
use rollplant::can::Frame;
use rollplant::plant::{PlantMode, faults_from_values};

/// ROLL_STATE as read back, deg and deg/s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Roll {
    pub angle_deg: f64,
    pub rate_dps: f64,
    pub lateral_accel: f64,
    pub counter: u64,
    pub echo: u8,
}

/// PLANT_STATUS as read back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Status {
    pub tick: u64,
    pub overruns: u64,
    pub worst_lateness_us: f64,
    pub mode: PlantMode,
    pub faults: FaultBits,
}

pub struct Bus {
    pub profile: Arc<BusProfile>,
}

impl Bus {
    pub fn new() -> Self {
        Self {
            profile: Arc::new(BusProfile::embedded().expect("the default profile loads")),
        }
    }

    fn input(&self, name: &str, values: &InputValues, counter: u64) -> Frame {
        let map = self
            .profile
            .inputs()
            .iter()
            .find(|m| m.name() == name)
            .unwrap_or_else(|| panic!("no input message {name}"));
        map.encode(&values.0, counter, 0)
    }

    pub fn steer(&self, deg: f64, counter: u64) -> Frame {
        let mut v = InputValues::default();
        v.set(Input::RoadWheelAngle, deg);
        self.input("STEER_CMD", &v, counter)
    }

    pub fn abar(&self, front_nm: f64, rear_nm: f64, counter: u64) -> Frame {
        let mut v = InputValues::default();
        v.set(Input::BarTorqueFront, front_nm);
        v.set(Input::BarTorqueRear, rear_nm);
        self.input("ABAR_CMD", &v, counter)
    }

    /// PLANT_CTRL: run code (0 Pause, 1 Run, 2 Reset), speed km/h, bar code (0 None, 1
    /// Passive, 2 Active).
    pub fn ctrl(&self, run: f64, kmh: f64, bar: f64) -> Frame {
        let mut v = InputValues::default();
        v.set(Input::RunCommand, run);
        v.set(Input::SpeedSetpoint, kmh);
        v.set(Input::BarMode, bar);
        self.input("PLANT_CTRL", &v, 0)
    }

    /// The output message's name and values, if `f` is one that decodes.
    pub fn output(&self, f: &Frame) -> Option<(&str, OutputValues)> {
        let (k, v) = self.profile.decode_output(f)?;
        Some((self.profile.outputs()[k].name(), v))
    }

    pub fn roll(&self, f: &Frame) -> Option<Roll> {
        let (name, v) = self.output(f)?;
        (name == "ROLL_STATE").then(|| Roll {
            angle_deg: v.get(Output::RollAngle),
            rate_dps: v.get(Output::RollRate),
            lateral_accel: v.get(Output::LateralAccel),
            counter: u64::from(f.data()[6] & 0x0F),
            echo: v.get(Output::SteerCounterEcho) as u8,
        })
    }

    pub fn status(&self, f: &Frame) -> Option<Status> {
        let (name, v) = self.output(f)?;
        (name == "PLANT_STATUS").then(|| Status {
            tick: v.get(Output::TickCounter) as u64,
            overruns: v.get(Output::OverrunCount) as u64,
            worst_lateness_us: v.get(Output::WorstLatenessUs),
            mode: PlantMode::from_code(v.get(Output::Mode)).expect("a known mode"),
            faults: faults_from_values(&v),
        })
    }
}
