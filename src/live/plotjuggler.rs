//! The PlotJuggler stream: one JSON object per sample, one UDP datagram each, for PlotJuggler's
//! "UDP Server" with the JSON message protocol (nested objects become `/state/roll_deg` and so
//! on; tick "use field as timestamp" with `timestamp`, model time in seconds).

use super::messages::{PlantStatus, SampleMessages, VehicleInputs, VehicleState, VehicleWheels};
use super::{Item, RecorderCounts, Sink};
use anyhow::Context;
use serde::Serialize;
use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};

/// One sample as PlotJuggler receives it.
#[derive(Serialize)]
pub struct PlotJugglerSample<'a> {
    /// Model time, s.
    pub timestamp: f64,
    /// `/vehicle/state`.
    pub state: &'a VehicleState,
    /// `/vehicle/wheels`.
    pub wheels: &'a VehicleWheels,
    /// `/vehicle/inputs`.
    pub inputs: &'a VehicleInputs,
    /// `/plant/status`.
    pub status: &'a PlantStatus,
}

/// Sends samples to one UDP address.
pub struct PlotJuggler {
    socket: UdpSocket,
    to: SocketAddr,
    counts: RecorderCounts,
    buf: Vec<u8>,
}

impl PlotJuggler {
    /// Resolves `addr` (HOST:PORT) and opens a non-blocking socket for it.
    pub fn connect(addr: &str) -> anyhow::Result<Self> {
        let to = addr
            .to_socket_addrs()
            .with_context(|| format!("--plotjuggler {addr}: not a HOST:PORT address"))?
            .next()
            .with_context(|| format!("--plotjuggler {addr}: the host has no address"))?;
        let local: SocketAddr = if to.is_ipv4() {
            "0.0.0.0:0".parse().expect("an address")
        } else {
            "[::]:0".parse().expect("an address")
        };
        let socket = UdpSocket::bind(local)
            .with_context(|| format!("--plotjuggler {addr}: cannot open a UDP socket"))?;
        socket.set_nonblocking(true)?;
        Ok(Self {
            socket,
            to,
            counts: RecorderCounts::default(),
            buf: Vec::with_capacity(2048),
        })
    }
}

impl Sink for PlotJuggler {
    fn record(&mut self, item: &Item) -> Result<(), String> {
        let Item::Sample { sample, status, .. } = item else {
            return Ok(());
        };
        let m = SampleMessages::of(sample, status);
        self.buf.clear();
        serde_json::to_writer(
            &mut self.buf,
            &PlotJugglerSample {
                timestamp: sample.time_s,
                state: &m.state,
                wheels: &m.wheels,
                inputs: &m.inputs,
                status: &m.status,
            },
        )
        .map_err(|e| e.to_string())?;
        // Nobody listening, or a full socket buffer: count it, the stream goes on.
        match self.socket.send_to(&self.buf, self.to) {
            Ok(_) => self.counts.written += 1,
            Err(_) => self.counts.errors += 1,
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<(), String> {
        Ok(())
    }

    fn counts(&self) -> RecorderCounts {
        self.counts.clone()
    }
}
