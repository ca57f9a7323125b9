//! Pure vehicle physics: state, inputs and parameters in, derivatives and outputs out.
//!
//! No clock, no I/O and no allocation in the step (`Vehicle::new` builds its lookup tables once):
//! the real-time loop and the offline simulator own time.
//! Units are SI and angles radians throughout. Axes follow ISO 8855 (x forward, y left, z up);
//! roll is positive with the left side up, so a left turn (positive lateral acceleration) rolls
//! the body positive and unloads the left wheels.

mod fastmath;
mod integrator;
mod io;
pub mod limits;
mod linear;
mod low_speed;
pub mod param_table;
mod params;
pub mod quantities;
mod stabilizer_bar;
mod state;
pub mod tire;
mod tire_table;
mod vehicle;

pub use integrator::{NonFiniteState, rk4_step};
pub use io::{BarMode, Drive, Inputs, Outputs};
pub use linear::{INPUT_DIM, Linearization, Mode, ModeKind, RK4_STABLE_REAL, rk4_stable_step};
pub use params::{
    ActiveBarParams, AxleParams, BarParams, BarTravel, BodyParams, PAPER_VEHICLE_TOML,
    PHYSICAL_VEHICLE_TOML, Seat, SpeedHoldParams, TireParams, VehicleParams,
};
pub use stabilizer_bar::StabilizerBar;
pub use state::{STATE_DIM, STATE_NAMES, State, WHEEL_NAMES};
pub use vehicle::Vehicle;
/// The reference right-hand side (feature `reference`): not part of the model's interface.
#[cfg(any(test, feature = "reference"))]
#[doc(hidden)]
pub use vehicle::reference;
