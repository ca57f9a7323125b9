//! `rollplant ecu --role controller`: only the active stabilizer bar controller, as an ECU under
//! test in another process would be. It reads ROLL_STATE and, while PLANT_STATUS reports the
//! plant Running (a reset makes it Idle, which restarts the PID from rest), runs the PID at
//! ABAR_CMD's period; it sends ABAR_CMD with its counter and checksum every period; it sends no steering and no PLANT_CTRL (the
//! driver, e.g. `rollplant test`, does). When ROLL_STATE falls silent for
//! [`super::ecu::ROLL_TIMEOUT_S`] it commands zero torque (the bar acts passively) and restarts the
//! PID from rest once ROLL_STATE is back; `--weak` turns that fail-safe off.

use std::sync::Arc;

use serde::Serialize;

use super::controller::{GuardedPid, PidSettings};
use crate::bus::BusProfile;
use crate::bus::quantity::{Input, InputValues, Output, OutputValues};
use crate::can::transport::{Event, IdFilter, Transport};
use crate::plant::MAX_FRAMES_PER_TICK;
use crate::rt::{Flow, LogSink, TickHandler, TickInfo};

/// What the controller counted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct ControllerCounts {
    /// ROLL_STATE frames decoded.
    pub roll_frames: u64,
    /// ABAR_CMD frames sent.
    pub abar_sent: u64,
    /// Frames of the plant that did not decode.
    pub bad_frames: u64,
    /// Failed sends.
    pub send_errors: u64,
    /// Times the fail-safe took over (ROLL_STATE silent).
    pub fail_safe_entries: u64,
    /// Largest |torque| commanded on either axle, N m.
    pub max_torque_nm: f64,
}

/// The controller role on a bus, as the loop's tick handler (one tick per ABAR_CMD period).
pub struct ControllerOnBus {
    profile: Arc<BusProfile>,
    bus: Box<dyn Transport>,
    /// The input messages carrying the bar torques.
    abar: Vec<usize>,
    pid: GuardedPid,
    command: InputValues,
    counter: u64,
    tick_s: f64,
    /// PLANT_STATUS last reported the plant Running.
    running: bool,
    counts: ControllerCounts,
}

impl ControllerOnBus {
    /// A controller on `bus`; `roll_timeout_s` is the fail-safe's timeout (`None`: no
    /// fail-safe, a weak ECU).
    pub fn new(
        profile: Arc<BusProfile>,
        bus: Box<dyn Transport>,
        settings: PidSettings,
        roll_timeout_s: Option<f64>,
    ) -> anyhow::Result<Self> {
        if profile.output_message(Output::RollAngle).is_none() {
            anyhow::bail!("the bus profile carries no roll angle");
        }
        let abar: Vec<usize> = [Input::BarTorqueFront, Input::BarTorqueRear]
            .iter()
            .filter_map(|q| profile.input_message(*q))
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .collect();
        let Some(&first) = abar.first() else {
            anyhow::bail!("the bus profile has no bar torque command to send");
        };
        let tick_s = profile.inputs()[first].period().as_secs_f64();
        Ok(Self {
            abar,
            pid: GuardedPid::new(settings, roll_timeout_s),
            command: InputValues::default(),
            counter: 0,
            tick_s,
            running: false,
            counts: ControllerCounts::default(),
            profile,
            bus,
        })
    }

    /// The frames the controller reads: the plant's outputs.
    pub fn filter(profile: &BusProfile) -> IdFilter {
        let ids: Vec<_> = profile.outputs().iter().map(|m| m.id()).collect();
        IdFilter::only(&ids)
    }

    /// The loop period: ABAR_CMD's, s.
    pub fn tick_s(&self) -> f64 {
        self.tick_s
    }

    /// What it counted so far.
    pub fn counts(&self) -> ControllerCounts {
        ControllerCounts {
            fail_safe_entries: self.pid.fail_safe_entries(),
            ..self.counts
        }
    }

    fn read(&mut self) {
        for _ in 0..MAX_FRAMES_PER_TICK {
            let Ok(Some(r)) = self.bus.recv() else {
                break;
            };
            let Event::Frame(frame) = r.event else {
                continue;
            };
            let Some(map) = self
                .profile
                .outputs()
                .iter()
                .find(|m| m.id() == frame.can_id())
            else {
                continue;
            };
            let mut v = OutputValues::default();
            if map.decode(&frame, &mut v.0).is_err() {
                self.counts.bad_frames += 1;
                continue;
            }
            let mode = v.get(Output::Mode);
            if !mode.is_nan() {
                let running = crate::plant::PlantMode::from_code(mode)
                    == Some(crate::plant::PlantMode::Running);
                if self.running && !running {
                    self.pid.restart();
                }
                self.running = running;
            }
            if !map.carries(Output::RollAngle.index()) {
                continue;
            }
            self.pid.roll(
                v.get(Output::RollAngle).to_radians(),
                v.get(Output::RollRate).to_radians(),
            );
            self.counts.roll_frames += 1;
        }
    }
}

impl<R> TickHandler<R> for ControllerOnBus {
    fn tick(&mut self, _tick: &TickInfo, _log: &mut LogSink<R>) -> Flow {
        self.read();
        let torque = self.pid.torque(self.tick_s, self.running);
        self.counts.max_torque_nm = self
            .counts
            .max_torque_nm
            .max(torque[0].abs())
            .max(torque[1].abs());
        self.command.set(Input::BarTorqueFront, torque[0]);
        self.command.set(Input::BarTorqueRear, torque[1]);
        self.counter = self.counter.wrapping_add(1);
        for &k in &self.abar {
            let frame = self.profile.inputs()[k].encode(&self.command.0, self.counter, 0);
            if self.bus.send(&frame).is_err() {
                self.counts.send_errors += 1;
            }
            self.counts.abar_sent += 1;
        }
        Flow::Continue
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::transport::VirtualBus;

    #[test]
    fn counter_rolls_on_roll_state_and_falls_back_when_it_stops() {
        let profile = Arc::new(BusProfile::embedded().unwrap());
        let name = format!("controller-test-{}", std::process::id());
        let mut plant = VirtualBus::open(Some(&name), &IdFilter::all());
        let bus = VirtualBus::open(Some(&name), &ControllerOnBus::filter(&profile));
        // The shipped hil-config/ecu.toml's gains.
        let pid = crate::ecu::PidSettings {
            kp: 600f64.to_degrees(),
            ki: 1000f64.to_degrees(),
            kd: 50f64.to_degrees(),
            torque_limit_nm: 3000.0,
            front_share: 0.6,
        };
        let mut c =
            ControllerOnBus::new(Arc::clone(&profile), Box::new(bus), pid, Some(0.02)).unwrap();
        let roll_map = &profile.outputs()[profile.output_message(Output::RollAngle).unwrap()];
        let mut v = OutputValues::default();
        v.set(Output::RollAngle, 3.0);
        v.set(Output::RollRate, 0.0);
        let info = TickInfo::on_time(0, 5_000_000);
        let torque = |plant: &mut VirtualBus| {
            let mut last = None;
            while let Ok(Some(r)) = plant.recv() {
                if let Event::Frame(f) = r.event {
                    let mut iv = InputValues::default();
                    if profile.inputs()[1].decode(&f, &mut iv.0).is_ok() {
                        last = Some(iv.get(Input::BarTorqueFront));
                    }
                }
            }
            last
        };
        let status = profile.output_message(Output::Mode).unwrap();
        let mut running = OutputValues::default();
        running.set(Output::Mode, 1.0);
        plant
            .send(&profile.outputs()[status].encode(&running.0, 0, 0))
            .unwrap();
        for k in 0..10 {
            plant.send(&roll_map.encode(&v.0, k, 0)).unwrap();
            TickHandler::<()>::tick(&mut c, &info, &mut LogSink::none());
        }
        let t = torque(&mut plant).unwrap();
        assert!(t < -100.0, "3 deg of roll asks for negative torque: {t}");
        // ROLL_STATE stops: after 20 ms (4 ticks of 5 ms) the torque is zero.
        for _ in 0..6 {
            TickHandler::<()>::tick(&mut c, &info, &mut LogSink::none());
        }
        assert_eq!(torque(&mut plant), Some(0.0));
        assert_eq!(c.counts().fail_safe_entries, 1);
    }
}
