//! rollplant: a real-time hardware-in-the-loop vehicle plant model.
//!
//! Data flows one way: a CAN frame comes in through a transport ([`can`]), the codec turns it
//! into a command, the loop ([`rt`]) hands the command to the model ([`model`]), and the model's
//! outputs go back through the codec to the transport.
#![deny(missing_docs)]
// Per-wheel and per-axle physics reads most clearly with the paper's indices.
#![allow(clippy::needless_range_loop)]

pub mod analysis;
pub mod bus;
pub mod campaign;
pub mod can;
pub mod commands;
pub mod config;
pub mod ecu;
pub mod live;
pub mod maneuver;
pub mod plant;
pub mod report;
pub mod rt;
pub mod sim;
pub mod tools;

/// The vehicle model and the road, from the `rollplant-model` crate (re-exported so that
/// `rollplant::model::...` and `crate::model::...` paths stay as they were).
pub use rollplant_model::{model, road};
