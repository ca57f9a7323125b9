//! The whole right-hand side: 7-DOF ride (eq. 1-2), 3-DOF double track (eq. 4-5), trajectory
//! (eq. 6), the stabilizer bar (eq. 3) and the active-bar actuator, as one pure function of
//! state, inputs and parameters.

use super::io::{BarMode, Drive, Inputs, Outputs};
use super::params::{BarTravel, VehicleParams};
use super::stabilizer_bar::StabilizerBar;
use super::state::State;
use super::tire;

/// +1 for a left wheel, -1 for a right one: the paper's (-1)^(j-1).
const SIDE: [f64; 4] = [1.0, -1.0, 1.0, -1.0];

/// Below this longitudinal speed, m/s, the speed hold stops solving for |v| (it would divide by
/// v_x) and drives along x.
const MIN_HOLD_VX: f64 = 0.5;

/// The vehicle model: validated parameters plus the constants derived from them once.
#[derive(Debug, Clone)]
pub struct Vehicle {
    params: VehicleParams,
    bar: StabilizerBar,
    /// Static load per wheel, N.
    static_load: [f64; 4],
    /// Longitudinal position of each wheel from the CG, m (+l1 front, -l2 rear).
    wheel_x: [f64; 4],
    /// Lateral position of each wheel from the CG, m (+t_w left).
    wheel_y: [f64; 4],
    total_mass: f64,
}

impl Vehicle {
    /// Prepares the model for stepping. The parameters are taken as valid (see
    /// [`crate::config`] for the checks made when they are loaded).
    pub fn new(params: VehicleParams) -> Self {
        let b = &params.body;
        let per_wheel = |f: &dyn Fn(usize) -> f64| std::array::from_fn(|k| f(k / 2));
        Self {
            bar: StabilizerBar::new(&params.stabilizer_bar),
            static_load: per_wheel(&|i| params.static_wheel_load(i)),
            wheel_x: per_wheel(&|i| {
                if i == 0 {
                    b.cg_to_front_axle_m
                } else {
                    -b.cg_to_rear_axle_m
                }
            }),
            wheel_y: std::array::from_fn(|k| SIDE[k] * params.axle(k / 2).half_track_m),
            total_mass: params.total_mass(),
            params,
        }
    }

    /// The parameters this model was built from.
    pub fn params(&self) -> &VehicleParams {
        &self.params
    }

    /// The stabilizer bar of eq. (3) as this model uses it.
    pub fn stabilizer_bar(&self) -> &StabilizerBar {
        &self.bar
    }

    /// Static vertical load per wheel (FL, FR, RL, RR), N.
    pub fn static_loads(&self) -> [f64; 4] {
        self.static_load
    }

    /// The time derivative of `x` under inputs `u`, and the outputs at that instant.
    pub fn derivative(&self, x: &State, u: &Inputs) -> (State, Outputs) {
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
            let f = tire::lateral(&p.tire, wheel_load[k], alpha);
            let fx = -f.fy * sin_s; // body axes
            let fy = f.fy * cos_s;
            force_x += fx;
            force_y += fy;
            yaw_moment += self.wheel_x[k] * fy - self.wheel_y[k] * fx + f.mz;
        }
        let m = self.total_mass;
        let vy_dot = force_y / m - x.yaw_rate * x.vx;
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
        if u.bar_mode != BarMode::None {
            for i in 0..2 {
                let (l, r) = (2 * i, 2 * i + 1);
                match p.stabilizer_bar.travel {
                    BarTravel::LeftRightDifference => {
                        let f = self.bar.wheel_force(x.wheel_heave[l] - x.wheel_heave[r]);
                        wheel_bar[l] = -f;
                        wheel_bar[r] = f;
                        bar_force[i] = f;
                    }
                    BarTravel::PerWheel => {
                        wheel_bar[l] = -self.bar.wheel_force(x.wheel_heave[l]);
                        wheel_bar[r] = self.bar.wheel_force(x.wheel_heave[r]);
                        bar_force[i] = 0.5 * (wheel_bar[r] - wheel_bar[l]);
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
        roll_moment +=
            ms * body.cg_to_roll_axis_m * roll_accel_input + x.bar_torque[0] + x.bar_torque[1];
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
            yaw_rate: yaw_moment / body.yaw_inertia_kgm2,
            yaw: x.yaw_rate,
            x: x.vx * cos_psi - x.vy * sin_psi,
            y: x.vx * sin_psi + x.vy * cos_psi,
            bar_torque: torque_rate,
        };
        let ltr = |i: usize| {
            let (l, r) = (wheel_load[2 * i], wheel_load[2 * i + 1]);
            if l + r > 0.0 { (r - l) / (l + r) } else { 0.0 }
        };
        let out = Outputs {
            roll: x.roll,
            roll_rate: x.roll_rate,
            pitch: x.pitch,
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
        };
        (rate, out)
    }
}
