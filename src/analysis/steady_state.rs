//! Steady-state cornering: Newton's method (LU on the Jacobian of [`Vehicle::linearize`]) for
//! the state at which every rate but yaw angle and position is zero, swept over the road-wheel
//! angle at a held speed, each point starting from the previous one.

use crate::model::{BarMode, Inputs, Outputs, STATE_DIM, State, Vehicle};
use nalgebra::{SMatrix, SVector};
use serde::Serialize;

/// The unknowns, as state indices: heave, roll, pitch, the four wheel heaves, v_x, v_y, yaw rate.
const UNKNOWNS: [usize; 10] = [0, 2, 4, 6, 7, 8, 9, 14, 15, 16];

/// The equations, as state indices of the rates that must vanish: heave, roll and pitch
/// accelerations, the four wheel accelerations, dv_x/dt, dv_y/dt and the yaw acceleration.
const EQUATIONS: [usize; 10] = [1, 3, 5, 10, 11, 12, 13, 14, 15, 16];

/// Converged when no unknown moves by more than this fraction of its scale (the Jacobian's
/// scales: 1 mm, 0.01 rad, 0.1 m/s...).
const TOLERANCE: f64 = 1e-11;

/// Newton iterations before giving up on a point.
const MAX_ITERATIONS: usize = 40;

/// Sweep step of the road-wheel angle, rad (0.05 deg).
const STEER_STEP: f64 = 0.05 * std::f64::consts::PI / 180.0;

/// Largest road-wheel angle swept, rad (15 deg).
const MAX_STEER: f64 = 15.0 * std::f64::consts::PI / 180.0;

/// Scales of the unknowns, for the convergence test: m, rad, m, m x4, m/s, m/s, rad/s.
const SCALE: [f64; 10] = [1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 0.1, 0.01, 1e-3];

/// One steady state of the sweep, in SI units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SteadyPoint {
    /// Road-wheel angle, rad.
    pub road_wheel_angle: f64,
    /// Lateral acceleration, m/s^2.
    pub lateral_accel: f64,
    /// Body roll, rad.
    pub roll: f64,
    /// Sideslip angle, rad.
    pub sideslip: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate: f64,
    /// Speed, m/s.
    pub speed: f64,
    /// Vertical load per wheel (FL, FR, RL, RR), N.
    pub wheel_load: [f64; 4],
    /// Passive bar force at the wheel per axle, N.
    pub bar_force: [f64; 2],
}

impl SteadyPoint {
    fn new(out: &Outputs) -> Self {
        Self {
            road_wheel_angle: out.road_wheel_angle,
            lateral_accel: out.lateral_accel,
            roll: out.roll,
            sideslip: out.sideslip,
            yaw_rate: out.yaw_rate,
            speed: out.speed,
            wheel_load: out.wheel_load,
            bar_force: out.bar_force,
        }
    }

    /// Load-transfer couple per axle, t_i (F_right - F_left), N m.
    pub fn load_transfer_couple(&self, half_track: [f64; 2]) -> [f64; 2] {
        [0, 1].map(|i| half_track[i] * (self.wheel_load[2 * i + 1] - self.wheel_load[2 * i]))
    }

    /// The lightest wheel's load, N.
    pub fn min_load(&self) -> f64 {
        self.wheel_load
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min)
    }
}

/// Newton's method for the steady state at `inputs` from `guess`. `None` when it does not
/// converge or leaves the finite numbers.
pub fn solve(vehicle: &Vehicle, inputs: &Inputs, guess: &State) -> Option<(State, SteadyPoint)> {
    let mut x = *guess;
    for _ in 0..MAX_ITERATIONS {
        let lin = vehicle.linearize(&x, inputs);
        let residual = SVector::<f64, 10>::from_fn(|r, _| lin.rate[EQUATIONS[r]]);
        let jacobian = SMatrix::<f64, 10, 10>::from_fn(|r, c| lin.a[(EQUATIONS[r], UNKNOWNS[c])]);
        let step = jacobian.lu().solve(&(-residual))?;
        let mut v: SVector<f64, STATE_DIM> = x.to_vector();
        let mut largest = 0.0f64;
        for (k, &s) in UNKNOWNS.iter().enumerate() {
            v[s] += step[k];
            largest = largest.max(step[k].abs() / SCALE[k]);
        }
        if !largest.is_finite() {
            return None;
        }
        x = State::from_vector(&v);
        if largest < TOLERANCE {
            let out = vehicle.derivative(&x, inputs).1;
            return Some((x, SteadyPoint::new(&out)));
        }
    }
    None
}

/// Why a sweep ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SweepEnd {
    /// A wheel lifted off (its load reached zero); the last point is at the lift-off.
    WheelLift,
    /// The lateral acceleration stopped rising with steer: the tires' limit.
    TireLimit,
    /// Newton found no steady state at the next angle.
    NoSteadyState,
    /// The largest road-wheel angle swept (15 deg) was reached.
    MaxSteer,
}

/// The steady states from straight driving up to the first wheel lift-off or the tires' limit,
/// at `speed` (m/s, held) with `bar`.
#[derive(Debug, Clone, Serialize)]
pub struct Sweep {
    /// The points, every 0.05 deg of road-wheel angle; at a lift-off the last one is placed at
    /// it by bisection.
    pub points: Vec<SteadyPoint>,
    /// Why the sweep ended.
    pub end: SweepEnd,
}

/// Sweeps the road-wheel angle at `speed` (m/s) with `bar` (an active bar with no command);
/// `None` if there is no steady state even at straight driving.
pub fn sweep(vehicle: &Vehicle, speed: f64, bar: BarMode) -> Option<Sweep> {
    let inputs_at = |delta: f64| Inputs {
        road_wheel_angle: delta,
        ..Inputs::new(bar, speed)
    };
    let (mut state, first) = solve(vehicle, &inputs_at(0.0), &State::straight(speed))?;
    let mut points = vec![first];
    let mut k = 1u32;
    let end = loop {
        let delta = f64::from(k) * STEER_STEP;
        if delta > MAX_STEER {
            break SweepEnd::MaxSteer;
        }
        let Some((next, point)) = solve(vehicle, &inputs_at(delta), &state) else {
            break SweepEnd::NoSteadyState;
        };
        let last = *points.last().expect("the sweep has a first point");
        if point.lateral_accel <= last.lateral_accel {
            break SweepEnd::TireLimit;
        }
        if point.min_load() <= 0.0 {
            // Bisect between the last point with all wheels down and this one.
            let (mut lo, mut hi) = ((last.road_wheel_angle, state), delta);
            let mut at_lift = last;
            for _ in 0..40 {
                let mid = 0.5 * (lo.0 + hi);
                match solve(vehicle, &inputs_at(mid), &lo.1) {
                    Some((s, p)) if p.min_load() > 0.0 => {
                        lo = (mid, s);
                        at_lift = p;
                    }
                    _ => hi = mid,
                }
            }
            points.push(at_lift);
            break SweepEnd::WheelLift;
        }
        points.push(point);
        state = next;
        k += 1;
    };
    Some(Sweep { points, end })
}

impl Sweep {
    /// Least-squares slope through the origin of `y` against `x` over the points whose lateral
    /// acceleration is at most `max_accel`, m/s^2 (the linear range).
    pub fn slope(
        &self,
        max_accel: f64,
        x: impl Fn(&SteadyPoint) -> f64,
        y: impl Fn(&SteadyPoint) -> f64,
    ) -> f64 {
        let (mut sxy, mut sxx) = (0.0, 0.0);
        for p in self.points.iter().filter(|p| p.lateral_accel <= max_accel) {
            sxy += x(p) * y(p);
            sxx += x(p) * x(p);
        }
        sxy / sxx
    }

    /// The point with the largest lateral acceleration.
    pub fn last(&self) -> &SteadyPoint {
        self.points.last().expect("a sweep has points")
    }

    /// The point nearest to lateral acceleration `accel`, m/s^2.
    pub fn nearest(&self, accel: f64) -> &SteadyPoint {
        self.points
            .iter()
            .min_by(|a, b| {
                (a.lateral_accel - accel)
                    .abs()
                    .total_cmp(&(b.lateral_accel - accel).abs())
            })
            .expect("a sweep has points")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::VehicleParams;

    #[test]
    fn newton_finds_a_state_where_every_rate_vanishes() {
        let v = Vehicle::new(VehicleParams::paper());
        let u = Inputs {
            road_wheel_angle: 1f64.to_radians(),
            ..Inputs::new(BarMode::Passive, 20.0)
        };
        let (x, point) = solve(&v, &u, &State::straight(20.0)).unwrap();
        let rate = v.derivative(&x, &u).0.to_vector();
        for &r in &EQUATIONS {
            assert!(rate[r].abs() < 1e-9, "rate {r}: {}", rate[r]);
        }
        // Steady cornering: a_y = r v_x (body axes), the speed held, the left side up.
        assert!((point.lateral_accel - point.yaw_rate * x.vx).abs() < 1e-9);
        assert!((point.speed - 20.0).abs() < 1e-9 && point.roll > 0.0);
    }

    #[test]
    fn the_sweep_rises_to_the_tires_limit() {
        let s = sweep(
            &Vehicle::new(VehicleParams::paper()),
            75.0 / 3.6,
            BarMode::Passive,
        )
        .unwrap();
        assert_eq!(s.end, SweepEnd::TireLimit);
        assert!(
            s.points
                .windows(2)
                .all(|w| w[1].lateral_accel > w[0].lateral_accel)
        );
        assert!(s.last().lateral_accel > 7.0, "{}", s.last().lateral_accel);
    }
}
