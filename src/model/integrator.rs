//! Fixed-step integration, outside the model: classic fourth-order Runge-Kutta.

use super::io::{Inputs, Outputs};
use super::state::State;
use super::vehicle::Vehicle;

/// The state became NaN or infinite: the step is refused and the state left as it was.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("non-finite state: `{state}` is {value} after the step from t = {time_s:.3} s")]
pub struct NonFiniteState {
    /// Name of the first offending state.
    pub state: &'static str,
    /// Its value (NaN or infinite).
    pub value: f64,
    /// Model time at the start of the refused step, s.
    pub time_s: f64,
}

/// Advances `state` by one RK4 step of `dt` seconds under `inputs` held constant, and returns the
/// outputs at the start of the step (they come with the first stage for free).
///
/// `time_s` is only used to report where a non-finite state appeared; the model itself does not
/// depend on time.
pub fn rk4_step(
    vehicle: &Vehicle,
    state: &mut State,
    inputs: &Inputs,
    dt: f64,
    time_s: f64,
) -> Result<Outputs, NonFiniteState> {
    let (k1, out) = vehicle.derivative(state, inputs);
    let (k2, _) = vehicle.derivative(&state.add_scaled(0.5 * dt, &k1), inputs);
    let (k3, _) = vehicle.derivative(&state.add_scaled(0.5 * dt, &k2), inputs);
    let (k4, _) = vehicle.derivative(&state.add_scaled(dt, &k3), inputs);
    let sum = k1
        .add_scaled(2.0, &k2)
        .add_scaled(2.0, &k3)
        .add_scaled(1.0, &k4);
    let next = state.add_scaled(dt / 6.0, &sum);
    if let Some(name) = next.first_non_finite() {
        let value = next
            .named_values()
            .into_iter()
            .find(|(n, _)| *n == name)
            .map_or(f64::NAN, |(_, v)| v);
        return Err(NonFiniteState {
            state: name,
            value,
            time_s,
        });
    }
    *state = next;
    Ok(out)
}
