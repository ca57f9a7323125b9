//! Fixed-step integration, outside the model: classic fourth-order Runge-Kutta.

use super::fastmath::SinCos4;
use super::io::{Inputs, Outputs};
use super::state::State;
use super::vehicle::{Intermediate, Vehicle};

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
/// outputs of the state *after* the step under those inputs: what the vehicle looks like at the
/// end of the step, so that a frame published with them describes the present, not the state
/// one step ago. They cost one more evaluation of the right-hand side (bit for bit
/// [`Vehicle::derivative`]`(state, inputs).1` of the new state).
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
    #[cfg(target_arch = "x86_64")]
    if vehicle.uses_avx2() {
        // SAFETY: the vehicle reports AVX2 only when the CPU has it (`Vehicle::new`).
        return unsafe { step_avx2(vehicle, state, inputs, dt, time_s) };
    }
    step(
        state,
        inputs,
        dt,
        time_s,
        |x, trig| vehicle.rates_baseline(x, inputs, trig),
        |x, m| vehicle.outputs(x, inputs, m),
    )
}

/// [`rk4_step`] on a right-hand side `rates`; the outputs (`outputs`) come from one more
/// evaluation at the new state.
///
/// The sines and cosines of the angles are computed once, at the first stage; the other stages
/// derive theirs from it (the stages move the angles by a few milliradians, see
/// [`SinCos4::near`]). The output evaluation computes its own, as [`Vehicle::derivative`] does.
#[inline(always)]
fn step(
    state: &mut State,
    inputs: &Inputs,
    dt: f64,
    time_s: f64,
    rates: impl Fn(&State, &SinCos4) -> (State, Intermediate),
    outputs: impl Fn(&State, &Intermediate) -> Outputs,
) -> Result<Outputs, NonFiniteState> {
    let base = SinCos4::new(Vehicle::angles(state, inputs));
    let stage = |x: &State| rates(x, &base.near(Vehicle::angles(x, inputs))).0;
    let (k1, _) = rates(state, &base);
    let k2 = stage(&state.add_scaled(0.5 * dt, &k1));
    let k3 = stage(&state.add_scaled(0.5 * dt, &k2));
    let k4 = stage(&state.add_scaled(dt, &k3));
    let sum = k1
        .add_scaled(2.0, &k2)
        .add_scaled(2.0, &k3)
        .add_scaled(1.0, &k4);
    let next = state.add_scaled(dt / 6.0, &sum);
    // The quick check on every step; the names only when it fails.
    if !next.is_finite() {
        let (name, value) = next
            .named_values()
            .into_iter()
            .find(|(_, v)| !v.is_finite())
            .unwrap_or(("?", f64::NAN));
        return Err(NonFiniteState {
            state: name,
            value,
            time_s,
        });
    }
    let (_, mid) = rates(&next, &SinCos4::new(Vehicle::angles(&next, inputs)));
    let out = outputs(&next, &mid);
    *state = next;
    Ok(out)
}

/// [`step`] compiled for AVX2 (the state arithmetic too), calling the AVX2 right-hand side.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn step_avx2(
    vehicle: &Vehicle,
    state: &mut State,
    inputs: &Inputs,
    dt: f64,
    time_s: f64,
) -> Result<Outputs, NonFiniteState> {
    step(
        state,
        inputs,
        dt,
        time_s,
        |x, trig| vehicle.rates_avx2(x, inputs, trig),
        |x, m| vehicle.outputs(x, inputs, m),
    )
}
