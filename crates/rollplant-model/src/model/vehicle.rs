//! The whole right-hand side: 7-DOF ride (eq. 1-2), 3-DOF double track (eq. 4-5), trajectory
//! (eq. 6), the stabilizer bar (eq. 3) and the active-bar actuator, as one pure function of
//! state, inputs and parameters.

use super::fastmath::{self, SinCos4};
use super::io::{BarMode, Drive, Inputs, Outputs};
use super::low_speed;
use super::params::{BarTravel, VehicleParams};
use super::stabilizer_bar::{ForceTable, StabilizerBar};
use super::state::State;
use super::tire_table::TireTable;
use crate::road::{Contact, RoadTable};
use std::sync::Arc;

#[cfg(any(test, feature = "reference"))]
#[path = "vehicle_reference.rs"]
pub mod reference;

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
    /// Eq. (3)'s inverse as a table, for the step.
    bar_table: ForceTable,
    /// The tire's load-dependent slopes as a table, for the step.
    tire_table: TireTable,
    /// Per-wheel copies of the axle values, so that the corner loops index arrays.
    tire_vertical: [f64; 4],
    spring: [f64; 4],
    damper: [f64; 4],
    /// Reciprocals of the constant divisors of the right-hand side: a multiply instead of a
    /// divide (several times slower, and not pipelined as well), at the cost of half an ulp.
    inv: Reciprocals,
    /// The road under the wheels, or none for the flat, dry road of the paper (the step then
    /// reads no table).
    road: Option<Arc<RoadTable>>,
    /// The CPU has AVX2, found once here: the step then runs the same code compiled for it
    /// (four lanes per instruction, three-operand forms). Without FMA, so the results are the
    /// same bits as the baseline SSE2 code's.
    avx2: bool,
}

/// One over each constant the right-hand side divides by.
#[derive(Debug, Clone, Copy)]
struct Reciprocals {
    total_mass: f64,
    sprung_mass: f64,
    /// Roll and pitch inertia about the roll and pitch axes (parallel-axis term added).
    roll_inertia: f64,
    pitch_inertia: f64,
    yaw_inertia: f64,
    unsprung_mass: [f64; 4],
    /// The track width of each axle (the active bar's couple arm).
    track: [f64; 2],
    actuator_time_constant: f64,
    hold_time_constant: f64,
}

/// The sum of the four wheels' terms, pairwise (front axle plus rear axle): three additions
/// that vectorise, where a running sum needs each lane extracted in turn.
#[inline(always)]
fn sum4(v: [f64; 4]) -> f64 {
    (v[0] + v[1]) + (v[2] + v[3])
}

/// True when the CPU (and OS) support AVX2; false off x86_64.
fn detect_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// What the right-hand side computes on the way and the outputs also need.
pub(super) struct Intermediate {
    wheel_load: [f64; 4],
    lateral_accel: f64,
    longitudinal_accel: f64,
    bar_force: [f64; 2],
    road: Contact,
    /// Body heave, roll and pitch accelerations, m/s^2 and rad/s^2.
    body_accel: [f64; 3],
}

impl Vehicle {
    /// Prepares the model for stepping. The parameters are taken as valid (see
    /// `rollplant::config` for the checks made when they are loaded).
    pub fn new(params: VehicleParams) -> Self {
        let b = &params.body;
        let per_wheel = |f: &dyn Fn(usize) -> f64| std::array::from_fn(|k| f(k / 2));
        let bar = StabilizerBar::new(&params.stabilizer_bar);
        let ms = b.sprung_mass_kg;
        Self {
            bar,
            bar_table: ForceTable::new(&bar),
            tire_table: TireTable::new(
                &params.tire,
                params.static_wheel_load(0).max(params.static_wheel_load(1)),
            ),
            tire_vertical: per_wheel(&|i| params.axle(i).tire_vertical_npm),
            spring: per_wheel(&|i| params.axle(i).spring_npm),
            damper: per_wheel(&|i| params.axle(i).damper_nspm),
            inv: Reciprocals {
                total_mass: 1.0 / params.total_mass(),
                sprung_mass: 1.0 / ms,
                roll_inertia: 1.0 / (b.roll_inertia_kgm2 + ms * b.cg_to_roll_axis_m.powi(2)),
                pitch_inertia: 1.0 / (b.pitch_inertia_kgm2 + ms * b.cg_to_pitch_axis_m.powi(2)),
                yaw_inertia: 1.0 / b.yaw_inertia_kgm2,
                unsprung_mass: per_wheel(&|i| 1.0 / params.axle(i).unsprung_mass_kg),
                track: [0, 1].map(|i| 1.0 / (2.0 * params.axle(i).half_track_m)),
                actuator_time_constant: 1.0 / params.active_bar.time_constant_s,
                hold_time_constant: 1.0 / params.speed_hold.time_constant_s,
            },
            road: None,
            avx2: detect_avx2(),
            static_load: per_wheel(&|i| params.static_wheel_load(i)),
            wheel_x: per_wheel(&|i| {
                if i == 0 {
                    b.cg_to_front_axle_m
                } else {
                    -b.cg_to_rear_axle_m
                }
            }),
            wheel_y: std::array::from_fn(|k| SIDE[k] * params.axle(k / 2).half_track_m),
            params,
        }
    }

    /// The parameters this model was built from.
    pub fn params(&self) -> &VehicleParams {
        &self.params
    }

    /// The same car on `road` (its road input r_ij and friction under each wheel). A flat road
    /// with the tire data's own friction everywhere ([`RoadTable::is_flat`]) is no road at all:
    /// the step is then bit for bit the flat road's.
    pub fn with_road(mut self, road: Arc<RoadTable>) -> Self {
        self.road = (!road.is_flat()).then_some(road);
        self
    }

    /// The road the car drives on, if not flat.
    pub fn road(&self) -> Option<&RoadTable> {
        self.road.as_deref()
    }

    /// The road under each wheel when the CG has travelled `distance_m` along its path.
    #[inline(always)]
    pub fn road_under(&self, distance_m: f64) -> Contact {
        match &self.road {
            None => Contact::FLAT,
            Some(road) => {
                let mut s = [0.0; 4];
                for k in 0..4 {
                    s[k] = distance_m + self.wheel_x[k];
                }
                road.under(s)
            }
        }
    }

    /// The stabilizer bar of eq. (3) as this model uses it.
    pub fn stabilizer_bar(&self) -> &StabilizerBar {
        &self.bar
    }

    /// Static vertical load per wheel (FL, FR, RL, RR), N.
    pub fn static_loads(&self) -> [f64; 4] {
        self.static_load
    }

    /// The same model on the baseline x86_64 code path (SSE2) even where the CPU has AVX2. The
    /// results are the same bits either way; this is for benchmarks and for checking that.
    pub fn with_baseline_simd(mut self) -> Self {
        self.avx2 = false;
        self
    }

    /// Makes the active-bar actuators' first-order lag `tau_s` s (a fault: a slow actuator), or
    /// the parameters' `active_bar.time_constant_s` again with `None`. [`params`](Self::params)
    /// keeps the nominal value.
    pub fn set_actuator_lag(&mut self, tau_s: Option<f64>) {
        let tau = tau_s.unwrap_or(self.params.active_bar.time_constant_s);
        self.inv.actuator_time_constant = 1.0 / tau;
    }

    /// Whether the step runs the AVX2 build of the right-hand side (detected in [`Vehicle::new`]).
    pub fn uses_avx2(&self) -> bool {
        self.avx2
    }

    /// The time derivative of `x` under inputs `u`, and the outputs at that instant.
    pub fn derivative(&self, x: &State, u: &Inputs) -> (State, Outputs) {
        let trig = SinCos4::new(Self::angles(x, u));
        #[cfg(target_arch = "x86_64")]
        let (rate, mid) = if self.avx2 {
            // SAFETY: `avx2` is only set when the CPU reported AVX2 (`detect_avx2`).
            unsafe { self.rates_avx2(x, u, &trig) }
        } else {
            self.rates_baseline(x, u, &trig)
        };
        #[cfg(not(target_arch = "x86_64"))]
        let (rate, mid) = self.rates_baseline(x, u, &trig);
        (rate, self.outputs(x, u, &mid))
    }

    /// The angles whose sines and cosines the right-hand side needs: road-wheel angle, roll and
    /// yaw (the fourth lane repeats the first, unused).
    #[inline(always)]
    pub(super) fn angles(x: &State, u: &Inputs) -> [f64; 4] {
        [u.road_wheel_angle, x.roll, x.yaw, u.road_wheel_angle]
    }

    /// [`Vehicle::rates`] on the baseline target (SSE2 on x86_64).
    #[inline(never)]
    pub(super) fn rates_baseline(
        &self,
        x: &State,
        u: &Inputs,
        trig: &SinCos4,
    ) -> (State, Intermediate) {
        self.rates(x, u, trig)
    }

    /// [`Vehicle::rates`] compiled for AVX2. FMA is deliberately not enabled: fused
    /// multiply-adds round differently and would make the bits depend on the CPU.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline(never)]
    pub(super) fn rates_avx2(
        &self,
        x: &State,
        u: &Inputs,
        trig: &SinCos4,
    ) -> (State, Intermediate) {
        self.rates(x, u, trig)
    }

    /// The right-hand side. The physics is the reference's (`vehicle_reference.rs`, the code as
    /// first written); what differs is rounding: the transcendental functions are the model's
    /// own (`fastmath`, within 3 ulp of libm's), eq. (3)'s inverse and the tire's load slopes
    /// come from tables (within 1e-12 and 1e-13), constant divisors are multiplied by their
    /// reciprocals and |v| is a square root instead of hypot (half an ulp each). The tests hold
    /// every rate to 1e-10 of the reference along the paper's runs.
    ///
    /// `trig` holds the sines and cosines of [`Vehicle::angles`] at `x` (the integrator derives
    /// them from the first stage's).
    #[inline(always)]
    fn rates(&self, x: &State, u: &Inputs, trig: &SinCos4) -> (State, Intermediate) {
        let p = &self.params;
        let body = &p.body;
        let delta = u.road_wheel_angle;
        let (sin, cos) = (trig.sin, trig.cos);
        let (sin_d, cos_d) = (sin[0], cos[0]);
        let (sin_phi, cos_phi) = (sin[1], cos[1]);
        let (sin_psi, cos_psi) = (sin[2], cos[2]);

        // The road under each wheel: its height r_ij and friction (flat and the tire data's own
        // without a road; then `z - 0.0`, `alpha * 1.0` and `1.0 * f` leave every value's
        // bits as they were).
        let road = self.road_under(x.distance);
        let mut inv_mu = [1.0; 4];
        if self.road.is_some() {
            for k in 0..4 {
                inv_mu[k] = 1.0 / road.mu[k];
            }
        }

        // Tires: vertical load from the tire spring between the road and the wheel, which
        // cannot pull (lift-off: the road drops away faster than the wheel follows).
        let mut wheel_load = [0.0; 4];
        let mut tire_force = [0.0; 4]; // change from static, on the unsprung mass, N
        for k in 0..4 {
            let deflection = x.wheel_heave[k] - road.height[k];
            let load = self.static_load[k] - self.tire_vertical[k] * deflection;
            wheel_load[k] = load.max(0.0);
            tire_force[k] = wheel_load[k] - self.static_load[k];
        }

        // Planar motion, eq. (4)-(5); the longitudinal tire slip is zero (no wheel spin DOF).
        // Slip angles and tire forces of the four wheels as lanes of one vector computation.
        let steer = [delta, delta, 0.0, 0.0];
        let sin_s = [sin_d, sin_d, 0.0, 0.0];
        let cos_s = [cos_d, cos_d, 1.0, 1.0];
        let mut alpha = [0.0; 4];
        for k in 0..4 {
            let vcx = x.vx - x.yaw_rate * self.wheel_y[k];
            let vcy = x.vy + x.yaw_rate * self.wheel_x[k];
            // The similarity method for a road of other friction (Pacejka, Tire and Vehicle
            // Dynamics, 3rd ed., 2012, sec. 4.3.2): F(alpha) = mu F0(alpha / mu), the peak
            // scaled by mu, the cornering stiffness (the carcass's) unchanged.
            alpha[k] = (steer[k] - fastmath::atan2(vcy, vcx)) * inv_mu[k];
        }
        let mut f = self.tire_table.lateral4(&p.tire, wheel_load, alpha);
        if self.road.is_some() {
            for k in 0..4 {
                f.fy[k] *= road.mu[k];
                f.mz[k] *= road.mu[k];
            }
        }
        // The per-wheel terms as vectors, then their sums.
        let (mut fx, mut fy, mut moment) = ([0.0; 4], [0.0; 4], [0.0; 4]);
        for k in 0..4 {
            fx[k] = -f.fy[k] * sin_s[k]; // body axes
            fy[k] = f.fy[k] * cos_s[k];
            moment[k] = self.wheel_x[k] * fy[k] - self.wheel_y[k] * fx[k] + f.mz[k];
        }
        let (force_x, force_y, yaw_moment) = (sum4(fx), sum4(fy), sum4(moment));
        let inv = &self.inv;
        // sqrt rather than hypot: within an ulp of it, and no libm call; hypot's overflow guard
        // only matters above 1e150 m/s.
        let speed = (x.vx * x.vx + x.vy * x.vy).sqrt();
        let (vy_dot, yaw_accel) = low_speed::planar_rates(
            speed,
            (x.vx, x.vy, x.yaw_rate),
            (delta, fastmath::tan),
            (
                body.cg_to_front_axle_m + body.cg_to_rear_axle_m,
                body.cg_to_rear_axle_m,
            ),
            (
                force_y * inv.total_mass - x.yaw_rate * x.vx,
                yaw_moment * inv.yaw_inertia,
            ),
        );
        let vx_dot = match u.drive {
            Drive::Coast => force_x * inv.total_mass + x.yaw_rate * x.vy,
            Drive::Hold(setpoint) => {
                let hold = &p.speed_hold;
                let accel = ((setpoint - speed) * inv.hold_time_constant)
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

        // Stabilizer bar, eq. (3), on the unsprung masses with sign (-1)^j; in the physical
        // reading its reaction is a roll moment on the body (`bar_moment`).
        let mut wheel_bar = [0.0; 4];
        let mut bar_force = [0.0; 2];
        let mut bar_moment = [0.0; 2];
        if u.bar_mode != BarMode::None {
            for (i, axle_force) in bar_force.iter_mut().enumerate() {
                let (l, r) = (2 * i, 2 * i + 1);
                match p.stabilizer_bar.travel {
                    BarTravel::LeftRightDifference => {
                        let f = self
                            .bar_table
                            .wheel_force(x.wheel_heave[l] - x.wheel_heave[r]);
                        wheel_bar[l] = -f;
                        wheel_bar[r] = f;
                        *axle_force = f;
                    }
                    BarTravel::PerWheel => {
                        wheel_bar[l] = -self.bar_table.wheel_force(x.wheel_heave[l]);
                        wheel_bar[r] = self.bar_table.wheel_force(x.wheel_heave[r]);
                        *axle_force = 0.5 * (wheel_bar[r] - wheel_bar[l]);
                    }
                    BarTravel::SuspensionRelative => {
                        // The two corners' heave and pitch terms cancel in the difference.
                        let track = self.wheel_y[l] - self.wheel_y[r];
                        let twist = x.wheel_heave[l] - x.wheel_heave[r] - track * x.roll;
                        let f = self.bar_table.wheel_force(twist);
                        wheel_bar[l] = -f;
                        wheel_bar[r] = f;
                        *axle_force = f;
                        bar_moment[i] = track * f;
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
            torque_rate[i] = (target - x.bar_torque[i]) * inv.actuator_time_constant;
            let couple = x.bar_torque[i] * inv.track[i];
            wheel_bar[2 * i] -= couple;
            wheel_bar[2 * i + 1] += couple;
        }

        // Ride, eq. (1)-(2): suspension forces on the body at each corner.
        let mut suspension = [0.0; 4];
        let (mut roll_arm, mut pitch_arm) = ([0.0; 4], [0.0; 4]);
        let mut wheel_accel = [0.0; 4];
        for k in 0..4 {
            let lever_x = self.wheel_x[k];
            let corner = x.heave + self.wheel_y[k] * x.roll + lever_x * x.pitch;
            let corner_rate = x.heave_rate + self.wheel_y[k] * x.roll_rate + lever_x * x.pitch_rate;
            suspension[k] = self.spring[k] * (x.wheel_heave[k] - corner)
                + self.damper[k] * (x.wheel_heave_rate[k] - corner_rate);
            roll_arm[k] = self.wheel_y[k] * suspension[k];
            pitch_arm[k] = lever_x * suspension[k];
            wheel_accel[k] = (tire_force[k] - suspension[k] + wheel_bar[k]) * inv.unsprung_mass[k];
        }
        let heave_force = sum4(suspension);
        let mut roll_moment = sum4(roll_arm);
        let mut pitch_moment = sum4(pitch_arm);
        let ms = body.sprung_mass_kg;
        let roll_accel_input = body.gravity_mps2 * sin_phi + lateral_accel * cos_phi;
        roll_moment +=
            ms * body.cg_to_roll_axis_m * roll_accel_input + x.bar_torque[0] + x.bar_torque[1];
        // Zero except in the physical reading; adding +0.0 leaves any other value's bits as
        // they were (only a -0.0 would become +0.0).
        roll_moment += bar_moment[0] + bar_moment[1];
        pitch_moment += ms * body.cg_to_pitch_axis_m * longitudinal_accel;

        let body_accel = [
            heave_force * inv.sprung_mass,
            roll_moment * inv.roll_inertia,
            pitch_moment * inv.pitch_inertia,
        ];
        let rate = State {
            heave: x.heave_rate,
            heave_rate: body_accel[0],
            roll: x.roll_rate,
            roll_rate: body_accel[1],
            pitch: x.pitch_rate,
            pitch_rate: body_accel[2],
            wheel_heave: x.wheel_heave_rate,
            wheel_heave_rate: wheel_accel,
            vx: vx_dot,
            vy: vy_dot,
            yaw_rate: yaw_accel,
            yaw: x.yaw_rate,
            x: x.vx * cos_psi - x.vy * sin_psi,
            y: x.vx * sin_psi + x.vy * cos_psi,
            bar_torque: torque_rate,
            distance: speed,
        };
        let mid = Intermediate {
            wheel_load,
            lateral_accel,
            longitudinal_accel,
            bar_force,
            road,
            body_accel,
        };
        (rate, mid)
    }

    /// The outputs at state `x` (once per step).
    #[inline(always)]
    pub(super) fn outputs(&self, x: &State, u: &Inputs, mid: &Intermediate) -> Outputs {
        let wheel_load = mid.wheel_load;
        let ltr = |i: usize| {
            let (l, r) = (wheel_load[2 * i], wheel_load[2 * i + 1]);
            if l + r > 0.0 { (r - l) / (l + r) } else { 0.0 }
        };
        Outputs {
            roll: x.roll,
            roll_rate: x.roll_rate,
            pitch: x.pitch,
            pitch_rate: x.pitch_rate,
            heave: x.heave,
            lateral_accel: mid.lateral_accel,
            longitudinal_accel: mid.longitudinal_accel,
            speed: (x.vx * x.vx + x.vy * x.vy).sqrt(),
            sideslip: fastmath::atan2(x.vy, x.vx),
            yaw_rate: x.yaw_rate,
            yaw: x.yaw,
            x: x.x,
            y: x.y,
            wheel_load,
            load_transfer_ratio: [ltr(0), ltr(1)],
            bar_force: mid.bar_force,
            bar_torque: x.bar_torque,
            road_wheel_angle: u.road_wheel_angle,
            heave_accel: mid.body_accel[0],
            roll_accel: mid.body_accel[1],
            pitch_accel: mid.body_accel[2],
            distance: x.distance,
            road_height: mid.road.height,
            road_mu: mid.road.mu,
        }
    }
}
