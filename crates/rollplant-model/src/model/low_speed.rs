//! Near a standstill the tyres' slip angles lose their meaning: `atan2(v_y, v_x)` of a vanishing
//! corner velocity swings to +-90 deg, and the Magic Formula then gives full lateral force to a
//! car that is hardly moving (a car held at 0 km/h by PLANT_CTRL showed 7.9 m/s^2 of lateral
//! acceleration and -167 deg of sideslip). Below [`BLEND_HIGH_MPS`] the planar rates are blended
//! with a kinematic single-track model, fully kinematic below [`BLEND_LOW_MPS`]:
//!
//! - the yaw rate relaxes to `v_x tan(delta) / L` and the lateral velocity to that yaw rate times
//!   the CG's distance to the rear axle (the rear axle rolling without slip), both with
//!   [`RELAXATION_S`];
//! - the blend weight of the tyre (dynamic) rates is `(|v| - low) / (high - low)`, clamped.
//!
//! At rest the lateral acceleration is then zero whatever the steering. Above [`BLEND_HIGH_MPS`]
//! nothing here runs, so the model is unchanged at driving speeds (the determinism hash is).

/// Speed from which the planar rates are the tyres' alone, m/s (7.2 km/h) [ENG].
pub const BLEND_HIGH_MPS: f64 = 2.0;

/// Speed below which they are the kinematic model's alone, m/s (1.8 km/h) [ENG].
pub const BLEND_LOW_MPS: f64 = 0.5;

/// Time constant of the kinematic model's approach to its yaw rate and lateral velocity, s
/// [ENG]: fast against the manoeuvres, slow against the 1 ms step.
pub const RELAXATION_S: f64 = 0.05;

/// The planar rates `(dv_y/dt, dr/dt)` at speed `speed` (m/s): the tyres' (`dynamic`) at driving
/// speed, unchanged; below [`BLEND_HIGH_MPS`] blended with the kinematic model's. `delta` is the
/// road-wheel angle (rad) and `tan` the tangent to take of it (the step's own or std's);
/// `wheelbase` and `cg_to_rear` in m.
#[inline(always)]
pub fn planar_rates(
    speed: f64,
    (vx, vy, yaw_rate): (f64, f64, f64),
    (delta, tan): (f64, fn(f64) -> f64),
    (wheelbase, cg_to_rear): (f64, f64),
    dynamic: (f64, f64),
) -> (f64, f64) {
    if speed >= BLEND_HIGH_MPS {
        return dynamic;
    }
    let w = ((speed - BLEND_LOW_MPS) / (BLEND_HIGH_MPS - BLEND_LOW_MPS)).clamp(0.0, 1.0);
    let yaw_kin = vx * tan(delta) / wheelbase;
    let vy_kin = yaw_kin * cg_to_rear;
    let kinematic = (
        (vy_kin - vy) / RELAXATION_S,
        (yaw_kin - yaw_rate) / RELAXATION_S,
    );
    (
        w * dynamic.0 + (1.0 - w) * kinematic.0,
        w * dynamic.1 + (1.0 - w) * kinematic.1,
    )
}
