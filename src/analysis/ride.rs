//! The ride in the frequency domain: the road under each wheel (r_ij) as an input of the
//! linearised model, the frequency responses from the road to the body's accelerations, the
//! suspension travels and the wheel loads, and the ISO 2631-1 weighted RMS the linear model
//! expects on an ISO 8608 road at a speed.
//!
//! B's road columns come from central differences of [`Vehicle::derivative`] on two roads per
//! wheel that raise (and lower) only that wheel's track under only that wheel's axle: the
//! model reads its road from a table, and the tire is linear in its deflection while it
//! touches, so the columns are exact to rounding. A road that is a function of distance reaches
//! the rear wheels a wheelbase after the front ones: on a road of displacement PSD Gd(n) at
//! speed V the four road inputs have the temporal cross-spectra
//! `S_kl(f) = Gd(f/V)/V * c_kl(f/V) * exp(j 2 pi f (x_k - x_l) / V)`, with c = 1 for two wheels
//! on one track and the tracks' coherence between the two sides; an output with frequency
//! response h (a row over the four inputs) has the PSD `h S h^H`, and its weighted RMS is
//! `sqrt(integral of |W(f)|^2 h S h^H df)` over the band the road covers at that speed.

use crate::model::{BarMode, Inputs, STATE_DIM, State, Vehicle};
use crate::road::RoadTable;
use crate::road::iso8608::{Iso8608, Tracks, coherence_sq};
use crate::sim::weighting::{Weighting, analog_gain};
use nalgebra::{Complex, DMatrix, SMatrix};
use serde::Serialize;
use std::f64::consts::PI;
use std::sync::Arc;

/// The road step of the central differences, m: far below the tire's static deflection (about
/// 30 mm), where the tire is linear.
const ROAD_STEP_M: f64 = 1e-3;

/// What a frequency response is taken of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RideOutput {
    /// The body's vertical acceleration at the CG, m/s^2.
    HeaveAccel,
    /// The body's roll acceleration, rad/s^2.
    RollAccel,
    /// The body's pitch acceleration, rad/s^2.
    PitchAccel,
    /// A wheel's suspension travel, m (the wheel up against the body: compression positive).
    SuspensionTravel(usize),
    /// A wheel's dynamic vertical load, N (its load less the static load).
    WheelLoad(usize),
}

/// The model linearised about straight driving with the road as an input:
/// dx/dt = A x + B_r r, r the road height under FL, FR, RL, RR (m).
#[derive(Debug, Clone)]
pub struct RideModel {
    /// df/dx at straight driving (the flat road).
    pub a: SMatrix<f64, STATE_DIM, STATE_DIM>,
    /// df/dr, one column per wheel (FL, FR, RL, RR), per m.
    pub b_road: SMatrix<f64, STATE_DIM, 4>,
    /// Each wheel's distance ahead of the CG, m.
    pub wheel_x: [f64; 4],
    /// Each wheel's distance left of the CG, m.
    pub wheel_y: [f64; 4],
    /// Each tire's vertical stiffness, N/m.
    pub tire_vertical_npm: [f64; 4],
    /// The speed it was linearised at, m/s.
    pub speed: f64,
}

/// The state index of a wheel's heave.
const WHEEL_HEAVE: usize = 6;

impl RideModel {
    /// `vehicle` linearised at straight driving at `speed` (m/s) with `bar`, the road inputs
    /// included.
    pub fn of(vehicle: &Vehicle, speed: f64, bar: BarMode) -> Self {
        let p = vehicle.params();
        let x = State::straight(speed);
        let u = Inputs::new(bar, speed);
        let a = vehicle.linearize(&x, &u).a;
        let (l1, l2) = (p.body.cg_to_front_axle_m, p.body.cg_to_rear_axle_m);
        let wheel_x = [l1, l1, -l2, -l2];
        let wheel_y: [f64; 4] =
            std::array::from_fn(|k| [1.0, -1.0][k % 2] * p.axle(k / 2).half_track_m);
        let tire_vertical_npm: [f64; 4] = std::array::from_fn(|k| p.axle(k / 2).tire_vertical_npm);
        // The state's distance is 0: the front wheels read the table at l1 > 0, the rear ones
        // before its start, where it holds its first value. Raising the track from 0.5 m on
        // lifts the front wheel only; up to 0.5 m, the rear one only.
        let step = 0.01;
        let samples = ((l1 + 1.0) / step).ceil() as usize + 1;
        let split = 0.5_f64.min(0.5 * l1);
        let rate = |k: usize, h: f64| {
            let (side, front) = (k % 2, k < 2);
            let mut height = [vec![0.0; samples], vec![0.0; samples]];
            for (i, z) in height[side].iter_mut().enumerate() {
                let s = i as f64 * step;
                if (s >= split) == front {
                    *z = h;
                }
            }
            let road = RoadTable::new(step, height, [vec![1.0; samples], vec![1.0; samples]])
                .expect("a table of equal-length tracks");
            let on_it = vehicle.clone().with_road(Arc::new(road));
            on_it.derivative(&x, &u).0.to_vector()
        };
        let mut b_road = SMatrix::<f64, STATE_DIM, 4>::zeros();
        for k in 0..4 {
            b_road.set_column(
                k,
                &((rate(k, ROAD_STEP_M) - rate(k, -ROAD_STEP_M)) / (2.0 * ROAD_STEP_M)),
            );
        }
        Self {
            a,
            b_road,
            wheel_x,
            wheel_y,
            tire_vertical_npm,
            speed,
        }
    }

    /// The responses of every [`RideOutput`] in `outputs` to each road input at `f_hz`: one
    /// row per output, one column per wheel (per m of road height). `None` if jwI - A is
    /// singular there (f = 0: the position states are integrators).
    pub fn response(&self, outputs: &[RideOutput], f_hz: f64) -> Option<Vec<[Complex<f64>; 4]>> {
        let w = 2.0 * PI * f_hz;
        let n = STATE_DIM;
        let m = DMatrix::from_fn(n, n, |i, j| {
            Complex::new(-self.a[(i, j)], if i == j { w } else { 0.0 })
        });
        let b = DMatrix::from_fn(n, 4, |i, j| Complex::new(self.b_road[(i, j)], 0.0));
        let x = m.lu().solve(&b)?;
        // The rate of state `i` (A x + B r) for road input j.
        let rate = |i: usize, j: usize| {
            (0..n).fold(Complex::new(self.b_road[(i, j)], 0.0), |acc, l| {
                acc + x[(l, j)] * self.a[(i, l)]
            })
        };
        Some(
            outputs
                .iter()
                .map(|o| {
                    std::array::from_fn(|j| match *o {
                        RideOutput::HeaveAccel => rate(1, j),
                        RideOutput::RollAccel => rate(3, j),
                        RideOutput::PitchAccel => rate(5, j),
                        RideOutput::SuspensionTravel(k) => {
                            x[(WHEEL_HEAVE + k, j)]
                                - x[(0, j)]
                                - x[(2, j)] * self.wheel_y[k]
                                - x[(4, j)] * self.wheel_x[k]
                        }
                        RideOutput::WheelLoad(k) => {
                            let road = if j == k { 1.0 } else { 0.0 };
                            (x[(WHEEL_HEAVE + k, j)] - road) * -self.tire_vertical_npm[k]
                        }
                    })
                })
                .collect(),
        )
    }

    /// The expected RMS of `output` weighted by `weighting` (`None`: unweighted) on `road` at
    /// the model's speed, from the linear model and the road's PSD: the integral over the
    /// temporal band the road covers at that speed, on `points` frequencies spaced evenly in
    /// log f.
    pub fn expected_rms(
        &self,
        output: RideOutput,
        road: &Iso8608,
        weighting: Option<Weighting>,
        points: usize,
    ) -> f64 {
        let v = self.speed;
        let (lo, hi) = (road.band.0 * v, road.band.1 * v);
        let ratio = (hi / lo).powf(1.0 / (points - 1) as f64);
        let mut psd = Vec::with_capacity(points);
        for i in 0..points {
            let f = lo * ratio.powi(i as i32);
            let Some(h) = self.response(&[output], f) else {
                continue;
            };
            let h = h[0];
            let n = f / v;
            let gd = road.gd(n) / v;
            let same_side = 1.0;
            let across = match road.tracks {
                Tracks::Identical => 1.0,
                Tracks::Independent => 0.0,
                Tracks::Coherent { track_width_m } => {
                    coherence_sq(road.gd_n0, road.waviness, track_width_m, n).sqrt()
                }
            };
            let mut s = 0.0;
            for k in 0..4 {
                for l in 0..4 {
                    let c = if k % 2 == l % 2 { same_side } else { across };
                    let phase = 2.0 * PI * f * (self.wheel_x[k] - self.wheel_x[l]) / v;
                    let cross = Complex::from_polar(gd * c, phase);
                    s += (h[k] * cross * h[l].conj()).re;
                }
            }
            let w = weighting.map_or(1.0, |k| analog_gain(k, f));
            psd.push((f, w * w * s));
        }
        let variance: f64 = psd
            .windows(2)
            .map(|p| 0.5 * (p[0].1 + p[1].1) * (p[1].0 - p[0].0))
            .sum();
        variance.max(0.0).sqrt()
    }
}

/// Where a frequency response's magnitude peaks, Hz, on `points` frequencies spaced evenly in
/// log f over [`from_hz`, `to_hz`], refined by a parabola through the largest sample and its
/// neighbours (in log f).
pub fn peak_hz(magnitude: impl Fn(f64) -> f64, from_hz: f64, to_hz: f64, points: usize) -> f64 {
    let ratio = (to_hz / from_hz).powf(1.0 / (points - 1) as f64);
    let f = |i: usize| from_hz * ratio.powi(i as i32);
    let m: Vec<f64> = (0..points).map(|i| magnitude(f(i))).collect();
    let k = (1..points - 1)
        .max_by(|&a, &b| m[a].total_cmp(&m[b]))
        .unwrap_or(0);
    let (y0, y1, y2) = (m[k - 1], m[k], m[k + 1]);
    let denom = y0 - 2.0 * y1 + y2;
    let shift = if denom.abs() > 0.0 {
        0.5 * (y0 - y2) / denom
    } else {
        0.0
    };
    f(k) * ratio.powf(shift)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::VehicleParams;

    #[test]
    fn the_road_columns_drive_only_the_wheels_they_belong_to() {
        let v = Vehicle::new(VehicleParams::paper());
        let m = RideModel::of(&v, 20.0, BarMode::Passive);
        let p = v.params();
        for k in 0..4 {
            // The road enters a wheel's acceleration only, through its tire: KT / m_u.
            let expected = p.axle(k / 2).tire_vertical_npm / p.axle(k / 2).unsprung_mass_kg;
            let col = m.b_road.column(k);
            let rate_row = WHEEL_HEAVE + 4 + k;
            assert!(
                (col[rate_row] - expected).abs() <= 1e-6 * expected,
                "wheel {k}: {} against KT/m_u {expected}",
                col[rate_row]
            );
            for (i, &b) in col.iter().enumerate() {
                if i != rate_row {
                    assert!(b.abs() <= 1e-6 * expected, "wheel {k}, state {i}: {b}");
                }
            }
        }
    }

    #[test]
    fn a_wheel_follows_a_slow_road_and_its_load_follows_a_fast_one() {
        let v = Vehicle::new(VehicleParams::paper());
        let m = RideModel::of(&v, 20.0, BarMode::Passive);
        let outs = [RideOutput::SuspensionTravel(0), RideOutput::WheelLoad(0)];
        // All four wheels in phase at 0.05 Hz: the car rides up and down with the road.
        let slow = m.response(&outs, 0.05).unwrap();
        let in_phase = |r: &[Complex<f64>; 4]| r.iter().sum::<Complex<f64>>();
        assert!(in_phase(&slow[0]).norm() < 0.01, "travel {:?}", slow[0]);
        // Far above wheel hop the wheel stands still: the load is the tire spring on the road.
        let fast = m.response(&outs, 200.0).unwrap();
        let kt = v.params().front.tire_vertical_npm;
        assert!(
            (fast[1][0].norm() / kt - 1.0).abs() < 0.05,
            "{} N/m against KT {kt}",
            fast[1][0].norm()
        );
    }
}
