//! The road under the wheels: pure data, no I/O; knows nothing of the vehicle.
//!
//! A road file ([`RoadSpec`]) lists sections along the path; building it gives the
//! [`RoadTable`] the model samples at each wheel's contact point.

pub mod iso8608;
pub mod psd;
mod spec;
mod table;

pub use spec::{Built, Measured, RoadError, RoadSpec, Section};
pub use table::{Contact, MIN_MU, RoadTable, TableError};
