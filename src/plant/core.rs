//! The plant's tick: supervise commands, step the model, publish.

use std::sync::Arc;

use super::fault_ctrl::{self, FaultCtrl};
use super::inject::Injector;
use super::mode::{NO_STEER_YET, PlantMode};
use super::publish::{Publisher, Status, output_values};
use super::settings::{PlantSettings, SteerFallback};
use crate::bus::quantity::Input;
use crate::bus::supervision::{Accepted, RejectKind, Rejection, RxConfig, RxCounts, RxSupervisor};
use crate::bus::{BusProfile, FaultBits};
use crate::can::{CanId, Frame};
use crate::model::{BarMode, Drive, Inputs, Outputs, State, Vehicle, rk4_step};

/// The run commands' codes (the `run_command` input).
pub mod run_command {
    /// Freeze the model.
    pub const PAUSE: f64 = 0.0;
    /// Step the model in real time.
    pub const RUN: f64 = 1.0;
    /// Return to the initial state and hold it until Run.
    pub const RESET: f64 = 2.0;
}

/// The bar mode of a `bar_mode` code (0 None, 1 Passive, 2 Active).
pub fn bar_mode_of_code(code: f64) -> Option<BarMode> {
    match code {
        0.0 => Some(BarMode::None),
        1.0 => Some(BarMode::Passive),
        2.0 => Some(BarMode::Active),
        _ => None,
    }
}

/// The `bar_mode` code of a bar mode.
pub fn bar_mode_code(mode: BarMode) -> f64 {
    match mode {
        BarMode::None => 0.0,
        BarMode::Passive => 1.0,
        BarMode::Active => 2.0,
    }
}

/// What the loop measured about the current tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TickTiming {
    /// The tick started more than a period late.
    pub overrun: bool,
    /// Wake-up lateness of this tick, ns.
    pub lateness_ns: u64,
    /// The loop woke later than it could catch up and skipped steps: raises RealTimeViolation.
    pub reanchored: bool,
    /// The tick ran back to back with the previous one to catch up with wall time.
    pub catch_up: bool,
}

/// One tick's result, for logging.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickRecord {
    /// Loop tick index (ticks executed since start).
    pub tick: u64,
    /// Model time since start or reset at the end of the tick's step, s: the instant `out`
    /// describes.
    pub model_time_s: f64,
    /// Outputs of the state after the tick's step (of the state as it is, when the model is
    /// not running): what the tick publishes.
    pub out: Outputs,
    /// Run state.
    pub mode: PlantMode,
    /// The steering command is timed out (the fallback steers).
    pub steer_timed_out: bool,
    /// Loop time of the tick, ns.
    pub now_ns: u64,
    /// The loop's timing of the tick.
    pub timing: TickTiming,
    /// The inputs the model stepped with (applied road-wheel angle, bar mode, bar torque command).
    pub inputs: Inputs,
    /// The last accepted road-wheel angle command, rad (the fallback may steer elsewhere).
    pub steer_command: f64,
    /// Faults seen so far: every closed status window's and the plant's own of the current one.
    pub faults: FaultBits,
    /// Frames rejected so far, by kind, in the order of `RejectKind::ALL`.
    pub rejected: [u64; 7],
}

/// Cumulative counters of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantCounters {
    /// Frames received by message, rejections by kind, error frames, timeouts.
    pub rx: RxCounts,
    /// The same for the ECU's own messages (`[ecu]` of the profile, indexed like
    /// `BusProfile::ecu().messages`): accepted, timeouts, rejections by kind per message.
    pub ecu: RxCounts,
    /// Frames published per output message, with its name.
    pub sent: Vec<(String, u64)>,
    /// Every fault bit raised during the run.
    pub faults_seen: FaultBits,
    /// Ticks executed.
    pub ticks: u64,
    /// FAULT_CTRL frames taken, refused and found invalid.
    pub fault_ctrl: FaultCtrlCounts,
}

/// What became of the FAULT_CTRL frames the plant read.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct FaultCtrlCounts {
    /// Frames taken (a slot set, scheduled or cleared).
    pub applied: u64,
    /// Frames refused: the plant was not started with `--allow-fault-injection`.
    pub refused: u64,
    /// Frames not taken because they were malformed or named no fault of this plant.
    pub invalid: u64,
}

/// Which input messages carry what, resolved at start.
#[derive(Debug, Clone, Copy)]
struct InputRoutes {
    steer: Option<usize>,
    /// The steering message's identifier, for a steering-lost fault to drop it unread.
    steer_id: Option<CanId>,
    bar_front: Option<usize>,
    bar_rear: Option<usize>,
}

/// The plant: model, bus profile, command supervision and publishing, with no clock of its own.
#[derive(Debug, Clone)]
pub struct Plant {
    vehicle: Vehicle,
    profile: Arc<BusProfile>,
    routes: InputRoutes,
    rx: RxSupervisor,
    /// The ECU's own messages (`[ecu]`), supervised though the plant reads none of them.
    ecu: RxSupervisor,
    /// Per input message: the ECU's node sends it (its first frame shows the ECU alive).
    ecu_inputs: Vec<bool>,
    /// The ECU has sent a frame: from then on all its messages are required.
    ecu_alive: bool,
    publisher: Publisher,
    /// The rest of the vehicle's messages (the profile's `[restbus]`), after the plant's own.
    restbus: crate::bus::restbus::Sender,
    settings: PlantSettings,
    state: State,
    inputs: Inputs,
    /// The last accepted road-wheel angle, rad.
    steer_target: f64,
    /// Counter of the last accepted steering command, echoed in the outputs.
    steer_echo: u64,
    steer_accepted: u64,
    mode: PlantMode,
    tick: u64,
    model_tick: u64,
    window_overruns: u32,
    window_lateness_ns: u64,
    window_faults: FaultBits,
    window_caught_up: u32,
    window_rx_drops: u32,
    faults_seen: FaultBits,
    inject: Injector,
    /// The actuators' time constant a lag fault has set, s (`None`: the vehicle's own).
    actuator_lag: Option<f64>,
    /// FAULT_CTRL's identifier, unless the profile uses it for a message of its own.
    fault_ctrl_id: Option<CanId>,
    fault_ctrl: FaultCtrlCounts,
    /// Why the last FAULT_CTRL frame was not taken, until the loop logs it.
    fault_ctrl_rejected: Option<FaultCtrlRejected>,
}

/// Why a FAULT_CTRL frame was not taken, for the log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaultCtrlRejected {
    /// The plant was not started with `--allow-fault-injection`.
    NotAllowed,
    /// The frame was malformed or named no fault of this plant.
    Invalid(fault_ctrl::FaultCtrlError),
}

impl Plant {
    /// A plant at straight-line equilibrium, running, speaking `profile`.
    pub fn new(vehicle: Vehicle, profile: Arc<BusProfile>, settings: PlantSettings) -> Self {
        let routes = InputRoutes {
            steer: profile.input_message(Input::RoadWheelAngle),
            steer_id: profile.input_id(Input::RoadWheelAngle),
            bar_front: profile.input_message(Input::BarTorqueFront),
            bar_rear: profile.input_message(Input::BarTorqueRear),
        };
        let rx = RxSupervisor::new(&profile, RxConfig::default());
        let ecu = RxSupervisor::ecu_messages(&profile, RxConfig::default());
        let node = profile.ecu().node.as_deref();
        let ecu_inputs = profile
            .inputs()
            .iter()
            .map(|m| {
                node.is_some()
                    && profile
                        .database()
                        .message_by_id(m.id())
                        .and_then(|d| d.transmitter())
                        == node
            })
            .collect();
        let fault_ctrl_id = fault_ctrl::fault_ctrl_free(&profile).then(fault_ctrl::fault_ctrl_id);
        let mut plant = Self {
            publisher: Publisher::new(&profile, settings.dt),
            restbus: crate::bus::restbus::Sender::new(
                profile.restbus(),
                std::time::Duration::from_secs_f64(settings.dt),
            ),
            vehicle,
            routes,
            rx,
            ecu,
            ecu_inputs,
            ecu_alive: false,
            profile,
            settings,
            state: State::straight(settings.speed),
            inputs: Inputs::new(settings.bar_mode, settings.speed),
            steer_target: 0.0,
            steer_echo: u64::from(NO_STEER_YET),
            steer_accepted: 0,
            mode: PlantMode::Running,
            tick: 0,
            model_tick: 0,
            window_overruns: 0,
            window_lateness_ns: 0,
            window_faults: FaultBits::NONE,
            window_caught_up: 0,
            window_rx_drops: 0,
            faults_seen: FaultBits::NONE,
            inject: Injector::default(),
            actuator_lag: None,
            fault_ctrl_id,
            fault_ctrl: FaultCtrlCounts::default(),
            fault_ctrl_rejected: None,
        };
        plant.inputs.bar_mode = settings.bar_mode;
        if !settings.hold_speed {
            plant.inputs.drive = Drive::Coast;
        }
        plant
    }

    /// The bus profile the plant speaks.
    pub fn profile(&self) -> &Arc<BusProfile> {
        &self.profile
    }

    /// The run state (Idle, Running, Paused, ...).
    pub fn mode(&self) -> PlantMode {
        self.mode
    }

    /// The settings the plant runs with.
    pub fn settings(&self) -> &PlantSettings {
        &self.settings
    }

    /// The vehicle.
    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    /// The model state now.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// The inputs applied in the last tick.
    pub fn inputs(&self) -> &Inputs {
        &self.inputs
    }

    /// The index the next tick will have (ticks executed so far).
    pub fn next_tick(&self) -> u64 {
        self.tick
    }

    /// Whether the plant publishes at least one frame in tick `tick`.
    pub fn publishes_at(&self, tick: u64) -> bool {
        self.publisher.any_due(tick) || self.restbus.any_due(tick)
    }

    /// Cumulative counters.
    pub fn counters(&self) -> PlantCounters {
        PlantCounters {
            rx: self.rx.counts().clone(),
            ecu: self.ecu.counts().clone(),
            sent: self.publisher.sent(&self.profile),
            faults_seen: self.faults_seen | self.window_faults,
            ticks: self.tick,
            fault_ctrl: self.fault_ctrl,
        }
    }

    /// Sets the bar mode asked for by PLANT_CTRL: the bar torques are required while it is
    /// Active, from `now_ns` on.
    fn set_bar_mode(&mut self, mode: BarMode, now_ns: u64) {
        self.inputs.bar_mode = mode;
        let active = mode == BarMode::Active;
        for k in [self.routes.bar_front, self.routes.bar_rear]
            .into_iter()
            .flatten()
        {
            self.rx.set_required(k, active, now_ns);
        }
    }

    fn reset(&mut self) {
        let speed = match self.inputs.drive {
            Drive::Hold(v) => v,
            Drive::Coast => self.settings.speed,
        };
        self.state = State::straight(speed);
        self.model_tick = 0;
        self.steer_target = 0.0;
        self.inputs.road_wheel_angle = 0.0;
        self.inputs.bar_torque_cmd = [0.0; 2];
    }

    /// Judges one received frame at time `now_ns` and applies it if valid. A rejected frame is
    /// counted and raised in the next status frame; it changes nothing else.
    pub fn receive(&mut self, frame: &Frame, now_ns: u64) {
        self.receive_arrived(frame, now_ns, now_ns);
    }

    /// As [`receive`](Self::receive) for a frame that arrived at `arrival_ns`, applied by the
    /// step at `now_ns` (see `RxSupervisor::accept_arrived`).
    pub fn receive_arrived(&mut self, frame: &Frame, arrival_ns: u64, now_ns: u64) {
        if Some(frame.can_id()) == self.fault_ctrl_id {
            self.fault_control(frame);
            return;
        }
        if self.inject.steering_lost() && self.routes.steer_id == Some(frame.can_id()) {
            return;
        }
        if self.ecu.knows(frame.can_id()) {
            let r = self.ecu.accept_arrived(frame, arrival_ns, now_ns);
            if matches!(r, Ok(_) | Err(Rejection::Synchronising { .. })) {
                self.ecu_alive_at(arrival_ns);
            }
            return;
        }
        let Ok(Accepted {
            message,
            counter,
            commands,
        }) = self.rx.accept_arrived(frame, arrival_ns, now_ns)
        else {
            return;
        };
        if self.ecu_inputs.get(message).copied().unwrap_or(false) {
            self.ecu_alive_at(arrival_ns);
        }
        // A command is waiting until its first frame, not timed out: it is required from then
        // on (the bar torques also from the PLANT_CTRL that asks for the active bar).
        let bar = [self.routes.bar_front, self.routes.bar_rear].contains(&Some(message));
        if Some(message) == self.routes.steer || (bar && self.inputs.bar_mode == BarMode::Active) {
            self.rx.set_required(message, true, arrival_ns);
        }
        if let Some(angle) = commands.road_wheel_angle {
            self.steer_target = angle;
            self.steer_accepted += 1;
            self.steer_echo = counter.unwrap_or(self.steer_accepted);
        }
        for (axle, torque) in commands.bar_torque.into_iter().enumerate() {
            if let Some(torque) = torque {
                self.inputs.bar_torque_cmd[axle] = torque;
            }
        }
        if let Some(speed) = commands.speed_setpoint
            && self.settings.hold_speed
        {
            self.inputs.drive = Drive::Hold(speed);
        }
        if let Some(mode) = commands.bar_mode.and_then(bar_mode_of_code) {
            self.set_bar_mode(mode, now_ns);
        }
        if let Some(run) = commands.run_command {
            match (run, self.mode) {
                (run_command::RESET, _) => {
                    self.reset();
                    self.mode = PlantMode::Idle;
                }
                (run_command::RUN, PlantMode::Idle | PlantMode::Paused) => {
                    self.mode = PlantMode::Running
                }
                (run_command::PAUSE, PlantMode::Running) => self.mode = PlantMode::Paused,
                _ => {}
            }
        }
    }

    /// The ECU's first frame (of its own messages, or a command its node sends): from `now_ns`
    /// on every one of its own messages is required, so one it never sends is missing too.
    fn ecu_alive_at(&mut self, now_ns: u64) {
        if !self.ecu_alive {
            self.ecu_alive = true;
            self.ecu.require_all(now_ns);
        }
    }

    /// Schedules faults to inject (replacing any schedule): see [`Injector`].
    pub fn inject(&mut self, mut injector: Injector) {
        if self.inject.accepts_remote() {
            injector.accept_remote();
        }
        self.inject = injector;
    }

    /// Takes faults over the bus from now on (FAULT_CTRL, see [`fault_ctrl`]); without this the
    /// plant refuses and counts them. Fails if the profile uses FAULT_CTRL's identifier.
    pub fn allow_fault_injection(&mut self) -> Result<(), String> {
        if self.fault_ctrl_id.is_none() {
            return Err(format!(
                "the bus profile uses {} for a message of its own: FAULT_CTRL cannot be read",
                fault_ctrl::fault_ctrl_id()
            ));
        }
        self.inject.accept_remote();
        Ok(())
    }

    fn fault_control(&mut self, frame: &Frame) {
        if !self.inject.accepts_remote() {
            self.fault_ctrl.refused += 1;
            self.fault_ctrl_rejected = Some(FaultCtrlRejected::NotAllowed);
            return;
        }
        let dt = self.settings.dt;
        let step = |ms: u32| (f64::from(ms) * 1e-3 / dt).round() as u64;
        let taken = FaultCtrl::decode(frame).and_then(|c| match c {
            FaultCtrl::Clear { slot } => Ok(self.inject.clear_slot(slot)?),
            FaultCtrl::Set {
                slot,
                kind,
                target,
                value,
            } => {
                let fault = FaultCtrl::fault(kind, target, value, &self.profile, self.settings.dt)?;
                Ok(self.inject.set_slot(slot, fault)?)
            }
            FaultCtrl::Schedule {
                slot,
                start_ms,
                duration_ms,
            } => {
                let from = step(start_ms);
                let to = match duration_ms {
                    0 => u64::MAX,
                    d => from + step(d).max(1),
                };
                // A When frame without a Count: every frame (of a checksum fault).
                self.inject.count_slot(slot, 0)?;
                Ok(self.inject.schedule_slot(slot, from, to)?)
            }
            FaultCtrl::ScheduleCounted {
                slot,
                start_ms,
                duration_ms,
                count,
            } => {
                let from = step(start_ms);
                let to = match duration_ms {
                    0 => u64::MAX,
                    d => from + step(d).max(1),
                };
                self.inject.count_slot(slot, count)?;
                Ok(self.inject.schedule_slot(slot, from, to)?)
            }
        });
        match taken {
            Ok(()) => self.fault_ctrl.applied += 1,
            Err(e) => {
                self.fault_ctrl.invalid += 1;
                self.fault_ctrl_rejected = Some(FaultCtrlRejected::Invalid(e));
            }
        }
    }

    /// Why the last FAULT_CTRL frame was not taken, once (the loop logs it).
    pub fn take_fault_ctrl_rejected(&mut self) -> Option<FaultCtrlRejected> {
        self.fault_ctrl_rejected.take()
    }

    /// Raises faults found outside the plant (the bus, the logs) in the current status window.
    pub fn raise(&mut self, faults: FaultBits) {
        self.window_faults |= faults;
    }

    /// Counts frames the kernel dropped before the plant could read them (`SO_RXQ_OVFL`):
    /// raises RxOverflow and adds them to the window's RxDrops.
    pub fn note_rx_drops(&mut self, count: u32) {
        if count > 0 {
            self.window_faults |= FaultBits::RX_OVERFLOW;
            self.window_rx_drops = self.window_rx_drops.saturating_add(count);
        }
    }

    /// Forgets the commands' counters after frames were lost before the plant read them: the
    /// next frame of each protected message is held (synchronising, no fault) and its
    /// successor accepted, so a loss of the plant's own is not a CounterJump of the ECU's.
    pub fn resynchronise(&mut self) {
        self.rx.resynchronise();
    }

    /// Counts error frames the transport reported.
    pub fn note_error_frames(&mut self, count: u64) {
        self.rx.note_error_frames(count);
    }

    /// One tick at time `now_ns`: applies the commands (or the timeout fallbacks), advances the
    /// model one step when running, and hands each due frame to `send`.
    pub fn tick(
        &mut self,
        now_ns: u64,
        timing: TickTiming,
        send: &mut impl FnMut(&Frame),
    ) -> TickRecord {
        let routes = self.routes;
        let (mut steer_timed_out, mut zero) = (false, [false; 2]);
        self.rx.check_timeouts(now_ns, |k| {
            steer_timed_out |= routes.steer == Some(k);
            zero[0] |= routes.bar_front == Some(k);
            zero[1] |= routes.bar_rear == Some(k);
        });
        self.inputs.road_wheel_angle = match (steer_timed_out, self.settings.steer_fallback) {
            (false, _) | (true, SteerFallback::HoldLast) => self.steer_target,
            (true, SteerFallback::RampToZero { rate }) => {
                let step = rate * self.settings.dt;
                let current = self.inputs.road_wheel_angle;
                let ramped = current - current.clamp(-step, step);
                // Forget the old target so a resumed command is the only way back up.
                self.steer_target = ramped;
                ramped
            }
        };
        self.ecu.check_timeouts(now_ns, |_| {});
        for (axle, z) in zero.into_iter().enumerate() {
            if z {
                self.inputs.bar_torque_cmd[axle] = 0.0;
            }
        }

        if self.inject.at(self.model_tick) {
            self.window_faults |= FaultBits::INJECTED_FAULT;
        }
        let lag = self.inject.actuator_lag();
        if lag != self.actuator_lag {
            self.vehicle.set_actuator_lag(lag);
            self.actuator_lag = lag;
        }
        let mut stepped = self.inputs;
        stepped.bar_torque_cmd = self.inject.torque(self.inputs.bar_torque_cmd);
        let time_s = self.model_tick as f64 * self.settings.dt;
        let out = if self.mode == PlantMode::Running {
            match rk4_step(
                &self.vehicle,
                &mut self.state,
                &stepped,
                self.settings.dt,
                time_s,
            ) {
                Ok(out) => {
                    self.model_tick += 1;
                    out
                }
                Err(_) => {
                    self.mode = PlantMode::Faulted;
                    self.window_faults |= FaultBits::NON_FINITE_STATE;
                    self.vehicle.derivative(&self.state, &stepped).1
                }
            }
        } else {
            self.vehicle.derivative(&self.state, &stepped).1
        };
        if out.wheel_lifted().iter().any(|&l| l) {
            self.window_faults |= FaultBits::WHEEL_LIFT_OFF;
        }
        // A rollover stops the model: Faulted, the state frozen and published as it is, with the
        // fault in every window, until a Reset.
        if out.rolled_over(self.vehicle.params().body.rollover_roll_rad) {
            self.window_faults |= FaultBits::ROLLOVER;
            self.mode = PlantMode::Faulted;
        }
        self.window_overruns += u32::from(timing.overrun);
        self.window_caught_up += u32::from(timing.catch_up);
        if timing.reanchored {
            self.window_faults |= FaultBits::REAL_TIME_VIOLATION;
        }
        self.window_lateness_ns = self.window_lateness_ns.max(timing.lateness_ns);

        let tick = self.tick;
        let status_due = self.publisher.status_due(tick);
        let faults = if status_due {
            self.rx.take_window_faults() | self.ecu.take_window_faults() | self.window_faults
        } else {
            FaultBits::NONE
        };
        let status = Status {
            tick,
            overruns: self.window_overruns,
            worst_lateness_ns: self.window_lateness_ns,
            mode: self.mode,
            faults,
            steer_echo: self.steer_echo,
            caught_up_steps: self.window_caught_up,
            rx_drops: self.window_rx_drops,
        };
        let mut values = output_values(&self.vehicle, &self.profile, &out, &status);
        if !self.inject.is_empty() {
            self.inject.sensors(&mut values);
        }
        self.publisher
            .publish(&self.profile, tick, &values, &mut self.inject, send);
        if self.inject.is_empty() {
            self.restbus.send_due(tick, &values, send);
        } else {
            let mut on_restbus = super::inject::OnRestbus {
                inject: &mut self.inject,
                base: self.profile.outputs().len(),
            };
            self.restbus
                .send_disturbed(tick, &values, &mut on_restbus, send);
        }
        if status_due {
            self.faults_seen |= faults;
            self.window_overruns = 0;
            self.window_lateness_ns = 0;
            self.window_faults = FaultBits::NONE;
            self.window_caught_up = 0;
            self.window_rx_drops = 0;
        }
        self.tick += 1;
        TickRecord {
            tick,
            model_time_s: self.model_tick as f64 * self.settings.dt,
            out,
            mode: self.mode,
            steer_timed_out,
            now_ns,
            timing,
            inputs: stepped,
            steer_command: self.steer_target,
            faults: self.faults_seen | self.window_faults,
            rejected: RejectKind::ALL.map(|k| self.rx.counts().rejected(k)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bus::quantity::InputValues;
    use crate::can::e2e;
    use crate::model::VehicleParams;

    fn plant(profile: &Arc<BusProfile>, bar_mode: BarMode) -> Plant {
        Plant::new(
            Vehicle::new(VehicleParams::paper()),
            Arc::clone(profile),
            PlantSettings {
                dt: 0.001,
                speed: 60.0 / 3.6,
                bar_mode,
                hold_speed: true,
                steer_fallback: SteerFallback::HoldLast,
                overrun: crate::plant::OverrunSetting::Skip,
            },
        )
    }

    /// A command is waiting until its first frame, not timed out (in real time the loop's
    /// clock is CLOCK_MONOTONIC, hours after its zero): a plant just started, with the active
    /// bar, reports no CommandTimeout however long the ECU takes to send. From its first frame
    /// on, the steering times out after 50 ms; the bar torques from the first ABAR_CMD or the
    /// PLANT_CTRL that asks for the active bar, after 250 ms.
    #[test]
    fn a_command_is_waiting_until_its_first_frame() {
        let profile = Arc::new(BusProfile::embedded().unwrap());
        let (steer, abar, ctrl) = (0, 1, 2);
        let start_ns = 3_600 * 1_000_000_000;
        let at = |ms: u64| start_ns + ms * 1_000_000;
        let mut plant = plant(&profile, BarMode::Active);
        let mut v = InputValues::default();
        v.set(Input::RoadWheelAngle, 1.0);
        v.set(Input::BarMode, bar_mode_code(BarMode::Active));
        v.set(Input::RunCommand, run_command::RUN);
        let tick = |plant: &mut Plant, ms: u64| {
            plant.tick(at(ms), TickTiming::default(), &mut |_| {});
            let rx = plant.counters().rx;
            (rx.timeouts(steer), rx.timeouts(abar))
        };
        for ms in 0..1000 {
            assert_eq!(tick(&mut plant, ms), (0, 0), "waiting, at {ms} ms");
        }
        // The first STEER_CMD synchronises the counter, the second is accepted at 1001 ms.
        for (k, ms) in [(0, 1000), (1, 1001)] {
            plant.receive(&profile.inputs()[steer].encode(&v.0, k, 0), at(ms));
        }
        plant.receive(&profile.inputs()[ctrl].encode(&v.0, 0, 0), at(1001));
        for ms in 1001..=1051 {
            assert_eq!(tick(&mut plant, ms), (0, 0), "at {ms} ms");
        }
        assert_eq!(tick(&mut plant, 1052), (1, 0));
        for ms in 1053..=1251 {
            assert_eq!(tick(&mut plant, ms), (1, 0), "at {ms} ms");
        }
        assert_eq!(tick(&mut plant, 1252), (1, 1));
        assert!(
            plant
                .counters()
                .faults_seen
                .contains(FaultBits::COMMAND_TIMEOUT)
        );
    }

    #[test]
    fn the_plant_computes_each_received_checksum_once() {
        let profile = Arc::new(BusProfile::embedded().unwrap());
        let mut plant = plant(&profile, BarMode::Passive);
        let mut v = InputValues::default();
        v.set(Input::RoadWheelAngle, 2.0);
        let frames: Vec<Frame> = (0..20)
            .map(|k| profile.inputs()[0].encode(&v.0, k, 0))
            .collect();
        let before = e2e::checksums_computed();
        for (k, f) in (0u64..).zip(&frames) {
            plant.receive(f, k * 1_000_000);
        }
        assert_eq!(e2e::checksums_computed() - before, 20);
        assert_eq!(plant.counters().rx.accepted(0), 19);
        assert_eq!(plant.steer_echo, 19 % 16);
        assert!((plant.steer_target - 2.0f64.to_radians()).abs() < 1e-12);
    }
}
