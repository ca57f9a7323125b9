//! The right-hand side as first written, on `std`'s libm and the Newton inverse of eq. (3): the
//! reference that the fast [`Vehicle::derivative`] is tested against. Test builds only, and builds
//! with the `reference` feature (the root crate's `tests/model_reference.rs`).
//! The right-hand side is kept verbatim, indexing loops and all.
#![allow(clippy::needless_range_loop)]

use super::super::io::{BarMode, Drive, Inputs, Outputs};
use super::super::params::BarTravel;
use super::super::state::State;
use super::super::tire;
use super::{MIN_HOLD_VX, Vehicle};

impl Vehicle {
    /// [`Vehicle::derivative`] as first written.
    pub fn derivative_reference(&self, x: &State, u: &Inputs) -> (State, Outputs) {
        let p = &self.params;
        let body = &p.body;
        let axle = [&p.front, &p.rear];

        // Tires: vertical load from the tire spring, which cannot pull (lift-off).
        let mut wheel_load = [0.0; 4];
        let mut tire_force = [0.0; 4]; // change from static, on the unsprung mass, N
        for k in 0..4 {
            let load = self.static_load[k] - axle[k / 2].tire_vertical_npm * x.wheel_heave[k];
            wheel_load[k] = load.max(0.0);
            tire_force[k] = wheel_load[k] - self.static_load[k];
        }

        // Planar motion, eq. (4)-(5); the longitudinal tire slip is zero (no wheel spin DOF).
        let delta = u.road_wheel_angle;
        let (sin_d, cos_d) = delta.sin_cos();
        let mut force_x = 0.0;
        let mut force_y = 0.0;
        let mut yaw_moment = 0.0;
        for k in 0..4 {
            let (steer, sin_s, cos_s) = if k < 2 {
                (delta, sin_d, cos_d)
            } else {
                (0.0, 0.0, 1.0)
            };
            let vcx = x.vx - x.yaw_rate * self.wheel_y[k];
            let vcy = x.vy + x.yaw_rate * self.wheel_x[k];
            let alpha = steer - vcy.atan2(vcx);
            let f = tire::reference::lateral(&p.tire, wheel_load[k], alpha);
            let fx = -f.fy * sin_s; // body axes
            let fy = f.fy * cos_s;
            force_x += fx;
            force_y += fy;
            yaw_moment += self.wheel_x[k] * fy - self.wheel_y[k] * fx + f.mz;
        }
        let m = self.params.total_mass();
        let (vy_dot, yaw_accel) = super::low_speed::planar_rates(
            x.vx.hypot(x.vy),
            (x.vx, x.vy, x.yaw_rate),
            (delta, f64::tan),
            (
                body.cg_to_front_axle_m + body.cg_to_rear_axle_m,
                body.cg_to_rear_axle_m,
            ),
            (
                force_y / m - x.yaw_rate * x.vx,
                yaw_moment / body.yaw_inertia_kgm2,
            ),
        );
        let vx_dot = match u.drive {
            Drive::Coast => force_x / m + x.yaw_rate * x.vy,
            Drive::Hold(setpoint) => {
                let hold = &p.speed_hold;
                let speed = x.vx.hypot(x.vy);
                let accel = ((setpoint - speed) / hold.time_constant_s)
                    .clamp(-hold.max_accel_mps2, hold.max_accel_mps2);
                // d|v|/dt = (v_x dv_x + v_y dv_y) / |v| = accel, solved for dv_x; near a
                // standstill (or spun round) the drive just accelerates along x.
                if x.vx > MIN_HOLD_VX {
                    (speed * accel - x.vy * vy_dot) / x.vx
                } else {
                    accel
                }
            }
        };
        let lateral_accel = vy_dot + x.yaw_rate * x.vx;
        let longitudinal_accel = vx_dot - x.yaw_rate * x.vy;

        // Stabilizer bar, eq. (3), on the unsprung masses with sign (-1)^j.
        let mut wheel_bar = [0.0; 4];
        let mut bar_force = [0.0; 2];
        let mut bar_moment = 0.0;
        if u.bar_mode != BarMode::None {
            for i in 0..2 {
                let (l, r) = (2 * i, 2 * i + 1);
                match p.stabilizer_bar.travel {
                    BarTravel::LeftRightDifference => {
                        let f = self
                            .bar
                            .wheel_force_reference(x.wheel_heave[l] - x.wheel_heave[r]);
                        wheel_bar[l] = -f;
                        wheel_bar[r] = f;
                        bar_force[i] = f;
                    }
                    BarTravel::PerWheel => {
                        wheel_bar[l] = -self.bar.wheel_force_reference(x.wheel_heave[l]);
                        wheel_bar[r] = self.bar.wheel_force_reference(x.wheel_heave[r]);
                        bar_force[i] = 0.5 * (wheel_bar[r] - wheel_bar[l]);
                    }
                    BarTravel::SuspensionRelative => {
                        // Each link's suspension deflection, wheel relative to body corner.
                        let deflection = |k: usize| {
                            x.wheel_heave[k]
                                - (x.heave + self.wheel_y[k] * x.roll + self.wheel_x[k] * x.pitch)
                        };
                        let f = self
                            .bar
                            .wheel_force_reference(deflection(l) - deflection(r));
                        wheel_bar[l] = -f;
                        wheel_bar[r] = f;
                        bar_force[i] = f;
                        // The reaction on the body: -f at the left link, +f at the right.
                        bar_moment += (self.wheel_y[l] - self.wheel_y[r]) * f;
                    }
                }
            }
        }

        // Active bar: a first-order actuator, a roll moment on the body and its reaction on the
        // axle as a couple on the two wheels.
        let act = &p.active_bar;
        let mut torque_rate = [0.0; 2];
        for i in 0..2 {
            let target = if u.bar_mode == BarMode::Active {
                u.bar_torque_cmd[i].clamp(-act.torque_limit_nm, act.torque_limit_nm)
            } else {
                0.0
            };
            torque_rate[i] = (target - x.bar_torque[i]) / act.time_constant_s;
            let couple = x.bar_torque[i] / (2.0 * axle[i].half_track_m);
            wheel_bar[2 * i] -= couple;
            wheel_bar[2 * i + 1] += couple;
        }

        // Ride, eq. (1)-(2): suspension forces on the body at each corner.
        let mut heave_force = 0.0;
        let mut roll_moment = 0.0;
        let mut pitch_moment = 0.0;
        let mut wheel_accel = [0.0; 4];
        for k in 0..4 {
            let a = axle[k / 2];
            let lever_x = self.wheel_x[k];
            let corner = x.heave + self.wheel_y[k] * x.roll + lever_x * x.pitch;
            let corner_rate = x.heave_rate + self.wheel_y[k] * x.roll_rate + lever_x * x.pitch_rate;
            let suspension = a.spring_npm * (x.wheel_heave[k] - corner)
                + a.damper_nspm * (x.wheel_heave_rate[k] - corner_rate);
            heave_force += suspension;
            roll_moment += self.wheel_y[k] * suspension;
            pitch_moment += lever_x * suspension;
            wheel_accel[k] = (tire_force[k] - suspension + wheel_bar[k]) / a.unsprung_mass_kg;
        }
        let ms = body.sprung_mass_kg;
        let (sin_phi, cos_phi) = x.roll.sin_cos();
        let roll_accel_input = body.gravity_mps2 * sin_phi + lateral_accel * cos_phi;
        roll_moment += ms * body.cg_to_roll_axis_m * roll_accel_input
            + x.bar_torque[0]
            + x.bar_torque[1]
            + bar_moment;
        pitch_moment += ms * body.cg_to_pitch_axis_m * longitudinal_accel;
        let roll_inertia = body.roll_inertia_kgm2 + ms * body.cg_to_roll_axis_m.powi(2);
        let pitch_inertia = body.pitch_inertia_kgm2 + ms * body.cg_to_pitch_axis_m.powi(2);

        let (sin_psi, cos_psi) = x.yaw.sin_cos();
        let rate = State {
            heave: x.heave_rate,
            heave_rate: heave_force / ms,
            roll: x.roll_rate,
            roll_rate: roll_moment / roll_inertia,
            pitch: x.pitch_rate,
            pitch_rate: pitch_moment / pitch_inertia,
            wheel_heave: x.wheel_heave_rate,
            wheel_heave_rate: wheel_accel,
            vx: vx_dot,
            vy: vy_dot,
            yaw_rate: yaw_accel,
            yaw: x.yaw_rate,
            x: x.vx * cos_psi - x.vy * sin_psi,
            y: x.vx * sin_psi + x.vy * cos_psi,
            bar_torque: torque_rate,
            distance: x.vx.hypot(x.vy),
        };
        let ltr = |i: usize| {
            let (l, r) = (wheel_load[2 * i], wheel_load[2 * i + 1]);
            if l + r > 0.0 { (r - l) / (l + r) } else { 0.0 }
        };
        let out = Outputs {
            roll: x.roll,
            roll_rate: x.roll_rate,
            pitch: x.pitch,
            pitch_rate: x.pitch_rate,
            heave: x.heave,
            lateral_accel,
            longitudinal_accel,
            speed: x.vx.hypot(x.vy),
            sideslip: x.vy.atan2(x.vx),
            yaw_rate: x.yaw_rate,
            yaw: x.yaw,
            x: x.x,
            y: x.y,
            wheel_load,
            load_transfer_ratio: [ltr(0), ltr(1)],
            bar_force,
            bar_torque: x.bar_torque,
            road_wheel_angle: delta,
            heave_accel: rate.heave_rate,
            roll_accel: rate.roll_rate,
            pitch_accel: rate.pitch_rate,
            distance: x.distance,
            road_height: [0.0; 4],
            road_mu: [1.0; 4],
        };
        (rate, out)
    }
}

/// [`crate::model::rk4_step`] on the reference right-hand side (no finiteness check).
pub fn rk4_step_reference(v: &Vehicle, x: &mut State, u: &Inputs, dt: f64) -> Outputs {
    let (k1, out) = v.derivative_reference(x, u);
    let (k2, _) = v.derivative_reference(&x.add_scaled(0.5 * dt, &k1), u);
    let (k3, _) = v.derivative_reference(&x.add_scaled(0.5 * dt, &k2), u);
    let (k4, _) = v.derivative_reference(&x.add_scaled(dt, &k3), u);
    let sum = k1
        .add_scaled(2.0, &k2)
        .add_scaled(2.0, &k3)
        .add_scaled(1.0, &k4);
    *x = x.add_scaled(dt / 6.0, &sum);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{VehicleParams, rk4_step};

    const DT: f64 = 1e-3;

    #[test]
    fn straight_driving_gives_the_reference_bits() {
        // No steering: every slip angle is zero and the fast functions are exact there.
        let v = Vehicle::new(VehicleParams::paper());
        let u = Inputs::new(BarMode::Passive, 20.0);
        let (mut a, mut b) = (State::straight(20.0), State::straight(20.0));
        for k in 0..1000 {
            rk4_step(&v, &mut a, &u, DT, f64::from(k) * DT).unwrap();
            rk4_step_reference(&v, &mut b, &u, DT);
        }
        assert_eq!(
            a.named_values().map(|(_, v)| v.to_bits()),
            b.named_values().map(|(_, v)| v.to_bits())
        );
    }
}
