//! rollplant's vehicle model, on its own: the physics ([`model`]) and the road under the wheels
//! ([`road`]). Pure: no clock, no I/O, no allocation in the step. The real-time plant, the
//! offline simulator and the FMU (`crates/rollplant-fmu`) all step this same code.
#![deny(missing_docs)]
// Per-wheel and per-axle physics reads most clearly with the paper's indices.
#![allow(clippy::needless_range_loop)]

pub mod model;
pub mod road;
