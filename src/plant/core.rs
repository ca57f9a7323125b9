//! The plant's tick: supervise commands, step the model, publish.

use super::publish::Publisher;
use super::settings::{PlantSettings, SteerFallback};
use crate::can::supervision::{Command, CommandKind, RxConfig, RxCounts, RxSupervisor};
use crate::can::{self, Codec, FaultBits, Frame, PlantMode, PlantStatus, RunCommand, SteerCmd};
use crate::model::{BarMode, Drive, Inputs, Outputs, State, Vehicle, rk4_step};
use std::time::Duration;

/// What the loop measured about the current tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TickTiming {
    /// The tick started more than a period late.
    pub overrun: bool,
    /// Wake-up lateness of this tick, ns.
    pub lateness_ns: u64,
}

/// One tick's result, for logging.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickRecord {
    /// Loop tick index (ticks executed since start).
    pub tick: u64,
    /// Model time since start or reset, s.
    pub model_time_s: f64,
    /// Outputs at the start of the step.
    pub out: Outputs,
    /// Run state.
    pub mode: PlantMode,
    /// STEER_CMD is timed out (the fallback steers).
    pub steer_timed_out: bool,
}

/// Cumulative counters of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantCounters {
    /// Frames received by kind, rejections by kind, error frames, timeouts.
    pub rx: RxCounts,
    /// Frames published per output message.
    pub sent: [(&'static str, u64); 6],
    /// Every fault bit raised during the run.
    pub faults_seen: FaultBits,
    /// Ticks executed.
    pub ticks: u64,
}

/// The plant: model, codec, command supervision and publishing, with no clock of its own.
#[derive(Debug, Clone)]
pub struct Plant {
    vehicle: Vehicle,
    codec: Codec,
    rx: RxSupervisor,
    publisher: Publisher,
    settings: PlantSettings,
    state: State,
    inputs: Inputs,
    /// The last accepted road-wheel angle, rad.
    steer_target: f64,
    /// Counter of the last accepted STEER_CMD, echoed in ROLL_STATE.
    steer_echo: u8,
    mode: PlantMode,
    tick: u64,
    model_tick: u64,
    window_overruns: u32,
    window_lateness_ns: u64,
    window_faults: FaultBits,
    faults_seen: FaultBits,
}

/// The STEER_CMD counter echoed in ROLL_STATE before any STEER_CMD was accepted: the value
/// before 0, so that an ECU counting from 0 sees the echo step on from it.
pub const NO_STEER_YET: u8 = 15;

fn model_bar(mode: can::BarMode) -> BarMode {
    match mode {
        can::BarMode::None => BarMode::None,
        can::BarMode::Passive => BarMode::Passive,
        can::BarMode::Active => BarMode::Active,
    }
}

impl Plant {
    /// A plant at straight-line equilibrium, running. The codec's STEER_CMD period sets how many
    /// periods make `command_timeout_s` (ABAR_CMD and PLANT_CTRL time out after as many of their
    /// own periods).
    pub fn new(vehicle: Vehicle, codec: Codec, settings: PlantSettings) -> Self {
        let steer_period = codec.layout::<SteerCmd>().period().as_secs_f64();
        let rx_config = RxConfig {
            timeout_periods: ((settings.command_timeout_s / steer_period).round() as u32).max(1),
            ..RxConfig::default()
        };
        let mut rx = RxSupervisor::new(&codec, rx_config);
        rx.set_required(CommandKind::Steer, true, 0);
        let mut plant = Self {
            publisher: Publisher::new(&codec, settings.dt),
            vehicle,
            rx,
            codec,
            settings,
            state: State::straight(settings.speed),
            inputs: Inputs::new(settings.bar_mode, settings.speed),
            steer_target: 0.0,
            steer_echo: NO_STEER_YET,
            mode: PlantMode::Running,
            tick: 0,
            model_tick: 0,
            window_overruns: 0,
            window_lateness_ns: 0,
            window_faults: FaultBits::NONE,
            faults_seen: FaultBits::NONE,
        };
        plant.set_bar_mode(settings.bar_mode, 0);
        if !settings.hold_speed {
            plant.inputs.drive = Drive::Coast;
        }
        plant
    }

    /// The codec the plant speaks.
    pub fn codec(&self) -> &Codec {
        &self.codec
    }

    /// The settings the plant runs with.
    pub fn settings(&self) -> &PlantSettings {
        &self.settings
    }

    /// The model state now.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// The inputs applied in the last tick.
    pub fn inputs(&self) -> &Inputs {
        &self.inputs
    }

    /// Cumulative counters.
    pub fn counters(&self) -> PlantCounters {
        PlantCounters {
            rx: *self.rx.counts(),
            sent: self.publisher.sent(),
            faults_seen: self.faults_seen | self.window_faults,
            ticks: self.tick,
        }
    }

    fn set_bar_mode(&mut self, mode: BarMode, now_ns: u64) {
        self.inputs.bar_mode = mode;
        self.rx
            .set_required(CommandKind::Abar, mode == BarMode::Active, now_ns);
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
    /// counted and raised in the next PLANT_STATUS; it changes nothing else.
    pub fn receive(&mut self, frame: &Frame, now_ns: u64) {
        let Ok(command) = self.rx.accept(frame, now_ns) else {
            return;
        };
        match command {
            Command::Steer(s) => {
                self.steer_target = s.road_wheel_angle;
                self.steer_echo = s.counter;
            }
            Command::Abar(a) => {
                self.inputs.bar_torque_cmd = [a.bar_torque_front, a.bar_torque_rear]
            }
            Command::Ctrl(c) => {
                if self.settings.hold_speed {
                    self.inputs.drive = Drive::Hold(c.speed_setpoint);
                }
                self.set_bar_mode(model_bar(c.bar_mode), now_ns);
                match (c.run, self.mode) {
                    (RunCommand::Reset, _) => {
                        self.reset();
                        self.mode = PlantMode::Idle;
                    }
                    (RunCommand::Run, PlantMode::Idle | PlantMode::Paused) => {
                        self.mode = PlantMode::Running
                    }
                    (RunCommand::Pause, PlantMode::Running) => self.mode = PlantMode::Paused,
                    _ => {}
                }
            }
        }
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
        let timed_out = self.rx.check_timeouts(now_ns);
        let steer_timed_out = timed_out.contains(CommandKind::Steer);
        self.inputs.road_wheel_angle = match (steer_timed_out, self.settings.steer_fallback) {
            (false, _) | (true, SteerFallback::HoldLast) => self.steer_target,
            (true, SteerFallback::RampToZero { rate_dps }) => {
                let step = rate_dps.to_radians() * self.settings.dt;
                let current = self.inputs.road_wheel_angle;
                let ramped = current - current.clamp(-step, step);
                // Forget the old target so a resumed STEER_CMD is the only way back up.
                self.steer_target = ramped;
                ramped
            }
        };
        if timed_out.contains(CommandKind::Abar) {
            self.inputs.bar_torque_cmd = [0.0; 2];
        }

        let time_s = self.model_tick as f64 * self.settings.dt;
        let out = if self.mode == PlantMode::Running {
            match rk4_step(
                &self.vehicle,
                &mut self.state,
                &self.inputs,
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
                    self.vehicle.derivative(&self.state, &self.inputs).1
                }
            }
        } else {
            self.vehicle.derivative(&self.state, &self.inputs).1
        };
        if out.wheel_lifted().iter().any(|&l| l) {
            self.window_faults |= FaultBits::WHEEL_LIFT_OFF;
        }
        if out.rolling_over() {
            self.window_faults |= FaultBits::ROLLOVER;
        }
        self.window_overruns += u32::from(timing.overrun);
        self.window_lateness_ns = self.window_lateness_ns.max(timing.lateness_ns);

        let tick = self.tick;
        let status_due = self.publisher.status_due(tick);
        let faults = if status_due {
            self.rx.take_window_faults() | self.window_faults
        } else {
            FaultBits::NONE
        };
        let status = PlantStatus {
            tick_counter: tick,
            overrun_count: self.window_overruns,
            worst_lateness: Duration::from_nanos(self.window_lateness_ns),
            mode: self.mode,
            faults,
        };
        self.publisher
            .publish(&self.codec, tick, &out, &status, self.steer_echo, send);
        if status_due {
            self.faults_seen |= faults;
            self.window_overruns = 0;
            self.window_lateness_ns = 0;
            self.window_faults = FaultBits::NONE;
        }
        self.tick += 1;
        TickRecord {
            tick,
            model_time_s: time_s,
            out,
            mode: self.mode,
            steer_timed_out,
        }
    }
}
