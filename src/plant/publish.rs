//! Publishing the plant's state by the bus profile's message periods.

use super::inject::Injector;
use super::mode::{NO_STEER_YET, PlantMode};
use crate::bus::quantity::{Output, OutputValues};
use crate::bus::{BusProfile, FaultBits};
use crate::can::Frame;
use crate::model::quantities::PhysicalValues;
use crate::model::{Outputs, Vehicle};

/// Period of the status window when no output message carries status quantities, s.
const DEFAULT_STATUS_PERIOD_S: f64 = 0.1;

/// The plant's health for the status outputs of one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Status {
    /// Loop tick index.
    pub tick: u64,
    /// Overruns in the status window.
    pub overruns: u32,
    /// Worst wake-up lateness in the window, ns.
    pub worst_lateness_ns: u64,
    /// Run state.
    pub mode: PlantMode,
    /// Faults of the window (empty except when the status frame is due).
    pub faults: FaultBits,
    /// Counter of the last accepted steering command.
    pub steer_echo: u64,
    /// Steps of the window run back to back to catch up with wall time.
    pub caught_up_steps: u32,
    /// Frames the kernel dropped in the window (receive queue full).
    pub rx_drops: u32,
}

/// Every output quantity of one tick, in its bus unit: the model's outputs, the vehicle's
/// geometry for the wheel speeds, and the plant's status.
pub fn output_values(
    vehicle: &Vehicle,
    profile: &BusProfile,
    out: &Outputs,
    status: &Status,
) -> OutputValues {
    use Output as O;
    let mut v = OutputValues::default();
    // The physical quantities from the model's one catalogue, in the bus's edge units.
    let si = PhysicalValues::of(vehicle, out);
    for &q in O::ALL {
        if let Some((p, edge)) = q.physical() {
            v.set(q, edge.from_si(si.get(p)));
        }
    }
    v.set(
        O::SteeringWheelAngle,
        out.road_wheel_angle.to_degrees() * profile.steering_ratio(),
    );
    v.set(O::TickCounter, status.tick as f64);
    v.set(O::SteerCounterEcho, status.steer_echo as f64);
    v.set(O::Mode, f64::from(status.mode.code()));
    v.set(O::OverrunCount, f64::from(status.overruns));
    v.set(O::WorstLatenessUs, status.worst_lateness_ns as f64 / 1e3);
    v.set(O::CaughtUpSteps, f64::from(status.caught_up_steps));
    v.set(O::RxDrops, f64::from(status.rx_drops));
    v.set(O::FaultBits, f64::from(status.faults.bits()));
    for (q, (bit, _)) in O::FAULTS.iter().zip(FaultBits::NAMED) {
        v.set(*q, f64::from(u8::from(status.faults.contains(bit))));
    }
    v
}

/// The inverse of [`output_values`] for what a bus carries: writes into `out` every model
/// output whose quantity in `v` is known (not NaN), converted back to SI. For the ECU side,
/// which rebuilds the run from decoded frames.
pub fn outputs_from_values(v: &OutputValues, out: &mut Outputs) {
    use Output as O;
    let set = |q: Output, field: &mut f64, to_si: fn(f64) -> f64| {
        let x = v.get(q);
        if !x.is_nan() {
            *field = to_si(x);
        }
    };
    let same = |x| x;
    let rad = f64::to_radians;
    let mps = |x| x / 3.6;
    set(O::RollAngle, &mut out.roll, rad);
    set(O::RollRate, &mut out.roll_rate, rad);
    set(O::LateralAccel, &mut out.lateral_accel, same);
    set(O::LongitudinalAccel, &mut out.longitudinal_accel, same);
    set(O::YawRate, &mut out.yaw_rate, rad);
    set(O::YawAngle, &mut out.yaw, rad);
    set(O::Sideslip, &mut out.sideslip, rad);
    set(O::Speed, &mut out.speed, mps);
    set(O::PitchAngle, &mut out.pitch, rad);
    set(O::PitchRate, &mut out.pitch_rate, rad);
    set(O::Heave, &mut out.heave, same);
    for k in 0..4 {
        set(O::WHEEL_LOADS[k], &mut out.wheel_load[k], same);
    }
    set(O::RoadWheelAngle, &mut out.road_wheel_angle, rad);
    set(O::PositionX, &mut out.x, same);
    set(O::PositionY, &mut out.y, same);
    set(O::BarForceFront, &mut out.bar_force[0], same);
    set(O::BarForceRear, &mut out.bar_force[1], same);
    set(O::BarTorqueFront, &mut out.bar_torque[0], same);
    set(O::BarTorqueRear, &mut out.bar_torque[1], same);
    set(O::LoadTransferFront, &mut out.load_transfer_ratio[0], same);
    set(O::LoadTransferRear, &mut out.load_transfer_ratio[1], same);
}

/// The fault bits among decoded status values: the `fault_bits` word and each fault output.
pub fn faults_from_values(v: &OutputValues) -> FaultBits {
    let mut faults = FaultBits::NONE;
    let word = v.get(Output::FaultBits);
    if word.is_finite() && word >= 0.0 {
        faults |= FaultBits::from_bits(word as u32);
    }
    for (q, (bit, _)) in Output::FAULTS.iter().zip(FaultBits::NAMED) {
        if v.get(*q) >= 0.5 {
            faults |= bit;
        }
    }
    faults
}

/// Whether an output is part of the status window (its frame closes the window).
fn is_status(q: Output) -> bool {
    matches!(
        q,
        Output::TickCounter
            | Output::Mode
            | Output::OverrunCount
            | Output::WorstLatenessUs
            | Output::CaughtUpSteps
            | Output::RxDrops
            | Output::FaultBits
    ) || Output::FAULTS.contains(&q)
}

/// Encodes the output messages when their periods are due, on the tick grid.
#[derive(Debug, Clone)]
pub struct Publisher {
    /// Period of each output message in ticks (the profile's order: by identifier).
    period_ticks: Vec<u64>,
    /// Next counter value per message.
    counters: Vec<u64>,
    /// Frames sent per message.
    sent: Vec<u64>,
    /// The tick each message was last due in (for a period fault).
    last: Vec<Option<u64>>,
    status_ticks: u64,
}

impl Publisher {
    /// A publisher for a loop of period `dt` seconds.
    pub fn new(profile: &BusProfile, dt: f64) -> Self {
        let ticks = |s: f64| ((s / dt).round() as u64).max(1);
        let period_ticks: Vec<u64> = profile
            .outputs()
            .iter()
            .map(|m| ticks(m.period().as_secs_f64()))
            .collect();
        let status_ticks = profile
            .outputs()
            .iter()
            .zip(&period_ticks)
            .find(|(m, _)| {
                Output::ALL
                    .iter()
                    .any(|q| is_status(*q) && m.carries(q.index()))
            })
            .map_or(ticks(DEFAULT_STATUS_PERIOD_S), |(_, t)| *t);
        let n = period_ticks.len();
        Self {
            period_ticks,
            counters: vec![0; n],
            sent: vec![0; n],
            last: vec![None; n],
            status_ticks,
        }
    }

    /// Frames sent so far per output message, with the message names.
    pub fn sent(&self, profile: &BusProfile) -> Vec<(String, u64)> {
        profile
            .outputs()
            .iter()
            .zip(&self.sent)
            .map(|(m, n)| (m.name().to_owned(), *n))
            .collect()
    }

    /// Whether any message is due at `tick`.
    pub fn any_due(&self, tick: u64) -> bool {
        self.period_ticks.iter().any(|&p| tick.is_multiple_of(p))
    }

    /// Whether the status window closes at `tick` (its frame is due).
    pub fn status_due(&self, tick: u64) -> bool {
        tick.is_multiple_of(self.status_ticks)
    }

    /// Encodes every message due at `tick` (each page of a multiplexed one) and hands each
    /// frame to `send`, in identifier order.
    ///
    /// `inject` may drop, freeze or damage frames or scale a message's period (see
    /// [`Injector`]); the message's own counter runs on regardless.
    pub fn publish(
        &mut self,
        profile: &BusProfile,
        tick: u64,
        values: &OutputValues,
        inject: &mut Injector,
        send: &mut impl FnMut(&Frame),
    ) {
        for (k, m) in profile.outputs().iter().enumerate() {
            let period = self.period_ticks[k];
            let due = match inject.period_scale(k) {
                None => tick.is_multiple_of(period),
                Some(f) => {
                    let scaled = ((period as f64 * f).round() as u64).max(1);
                    self.last[k].is_none_or(|t| tick >= t + scaled)
                }
            };
            if !due {
                continue;
            }
            self.last[k] = Some(tick);
            for page in 0..m.pages() {
                let counter = inject.counter(k, self.counters[k]);
                let mut frame = m.encode(&inject.values_for(k, values).0, counter, page);
                self.counters[k] = self.counters[k].wrapping_add(1);
                if inject.sends(k) {
                    inject.damage(
                        k,
                        &mut frame,
                        m.protected().and_then(|p| p.protection.checksum_byte),
                    );
                    send(&frame);
                    self.sent[k] += 1;
                }
            }
        }
    }
}

/// The frames the plant would have published during an offline run, with their times (ns from
/// the start of the run): the same schedule and encoding as the real-time loop, a fault-free
/// running status, and no steering command read (the steering came from the rule, not the bus).
/// Tick `k` at `k * dt` publishes `samples[k + 1]`, the outputs after its step (see
/// [`crate::sim::simulate`]); `samples[0]`, the state before the first step, is not published.
/// The profile's restbus goes out after the plant's own frames of each tick, as in the loop.
pub fn offline_frames(
    vehicle: &Vehicle,
    profile: &BusProfile,
    samples: &[crate::sim::Sample],
    dt: f64,
) -> Vec<(u64, Frame)> {
    let mut publisher = Publisher::new(profile, dt);
    let mut restbus =
        crate::bus::restbus::Sender::new(profile.restbus(), std::time::Duration::from_secs_f64(dt));
    let mut no_faults = Injector::default();
    let mut frames = Vec::new();
    for (tick, s) in samples.iter().skip(1).enumerate() {
        let mut faults = FaultBits::NONE;
        if s.out.wheel_lifted().iter().any(|&l| l) {
            faults |= FaultBits::WHEEL_LIFT_OFF;
        }
        if s.out.rolled_over(vehicle.params().body.rollover_roll_rad) {
            faults |= FaultBits::ROLLOVER;
        }
        let status = Status {
            tick: tick as u64,
            overruns: 0,
            worst_lateness_ns: 0,
            mode: PlantMode::Running,
            faults,
            steer_echo: u64::from(NO_STEER_YET),
            caught_up_steps: 0,
            rx_drops: 0,
        };
        let time_ns = (tick as f64 * dt * 1e9).round() as u64;
        let values = output_values(vehicle, profile, &s.out, &status);
        let mut push = |f: &Frame| frames.push((time_ns, *f));
        publisher.publish(profile, tick as u64, &values, &mut no_faults, &mut push);
        restbus.send_due(tick as u64, &values, &mut push);
    }
    frames
}
