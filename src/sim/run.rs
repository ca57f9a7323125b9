//! Playing a steering rule into the model on a fixed time grid.

use crate::maneuver::SteeringRule;
use crate::model::{BarMode, Drive, Inputs, NonFiniteState, Outputs, State, Vehicle, rk4_step};

/// How to run one offline simulation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimSettings {
    /// Initial (and held) speed, m/s.
    pub speed: f64,
    /// Which bar the car has.
    pub bar_mode: BarMode,
    /// Hold the speed (the paper) or coast.
    pub hold_speed: bool,
    /// Integration step, s.
    pub dt: f64,
    /// Simulated time, s.
    pub duration: f64,
}

/// The outputs at one instant of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Model time, s.
    pub time: f64,
    /// The outputs at that time.
    pub out: Outputs,
}

/// Runs `rule` from straight-line equilibrium; returns the sample at 0 and one per step, and the
/// final state. A rollover (roll past the vehicle's `rollover_roll_deg`) ends the run at the
/// sample that shows it ([`Summary::rolled_over_at_s`](super::Summary::rolled_over_at_s)).
///
/// The steering is sampled at the start of each step and held over it (as the plant holds the
/// command it read in a tick). The sample at `(k + 1) * dt` is the outputs of the state after
/// step `k` under that step's inputs: what the plant publishes in tick `k`, bit for bit.
pub fn simulate(
    vehicle: &Vehicle,
    rule: &SteeringRule,
    s: &SimSettings,
) -> Result<(Vec<Sample>, State), NonFiniteState> {
    let steps = (s.duration / s.dt).round() as u64;
    let mut state = State::straight(s.speed);
    let mut inputs = Inputs::new(s.bar_mode, s.speed);
    if !s.hold_speed {
        inputs.drive = Drive::Coast;
    }
    let mut samples = Vec::with_capacity(steps as usize + 1);
    inputs.road_wheel_angle = rule.angle_at(0.0);
    samples.push(Sample {
        time: 0.0,
        out: vehicle.derivative(&state, &inputs).1,
    });
    for k in 0..steps {
        // Time from the tick index, not by accumulation, so the grid does not drift.
        let time = k as f64 * s.dt;
        inputs.road_wheel_angle = rule.angle_at(time);
        let out = rk4_step(vehicle, &mut state, &inputs, s.dt, time)?;
        samples.push(Sample {
            time: (k + 1) as f64 * s.dt,
            out,
        });
        // A rollover ends the run (the plant faults and freezes there too).
        if out.rolled_over(vehicle.params().body.rollover_roll_rad) {
            break;
        }
    }
    Ok((samples, state))
}
