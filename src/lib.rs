//! rollplant: a real-time hardware-in-the-loop vehicle plant model.
//!
//! Data flows one way: a CAN frame comes in through a transport ([`can`]), the codec turns it
//! into a command, the loop ([`rt`]) hands the command to the model ([`model`]), and the model's
//! outputs go back through the codec to the transport.
#![deny(missing_docs)]

pub mod can;
pub mod model;
pub mod rt;
