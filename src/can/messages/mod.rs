//! The typed messages of `dbc/rollplant.dbc`, with fields in SI units.
//!
//! Angles are radians, rates rad/s, speeds m/s, accelerations m/s^2, forces N, torques N m,
//! positions m. The codec converts to the DBC's units (deg, deg/s, km/h) at the bit level.

mod commands;
mod outputs;
mod status;

pub use commands::{AbarCmd, BarMode, PlantCtrl, RunCommand, SteerCmd};
pub use outputs::{BarState, Motion, Position, RollState, WheelLoads};
pub use status::{PlantMode, PlantStatus};

pub(crate) use commands::{AbarCmdLayout, PlantCtrlLayout, SteerCmdLayout};

use super::dbc::{Database, DbcError};

/// Every message's layout, looked up once at start-up.
#[derive(Debug, Clone)]
pub(crate) struct Layouts {
    pub(crate) steer_cmd: SteerCmdLayout,
    pub(crate) abar_cmd: AbarCmdLayout,
    pub(crate) plant_ctrl: PlantCtrlLayout,
    pub(crate) roll_state: outputs::RollStateLayout,
    pub(crate) wheel_loads: outputs::WheelLoadsLayout,
    pub(crate) motion: outputs::MotionLayout,
    pub(crate) position: outputs::PositionLayout,
    pub(crate) bar_state: outputs::BarStateLayout,
    pub(crate) plant_status: status::PlantStatusLayout,
}

impl Layouts {
    pub(crate) fn load(db: &Database) -> Result<Self, DbcError> {
        Ok(Self {
            steer_cmd: SteerCmdLayout::load(db)?,
            abar_cmd: AbarCmdLayout::load(db)?,
            plant_ctrl: PlantCtrlLayout::load(db)?,
            roll_state: outputs::RollStateLayout::load(db)?,
            wheel_loads: outputs::WheelLoadsLayout::load(db)?,
            motion: outputs::MotionLayout::load(db)?,
            position: outputs::PositionLayout::load(db)?,
            bar_state: outputs::BarStateLayout::load(db)?,
            plant_status: status::PlantStatusLayout::load(db)?,
        })
    }
}

/// km/h per m/s.
const KMH_PER_MPS: f64 = 3.6;
