//! The ride of a run: ISO 2631-1 weighted body accelerations (comfort) and the wheels' dynamic
//! loads (grip), the figures a rough road is judged by.

use super::run::Sample;
use super::weighting::{RideStats, Weighting, WeightingError, WeightingFilter};
use crate::model::{Seat, WHEEL_NAMES};
use serde::Serialize;
use std::fmt::Write;

/// A wheel is "unloaded" below this fraction of its static load (the time below it is a
/// figure of road holding).
pub const UNLOADED_FRACTION: f64 = 0.5;

/// Ride comfort and road holding over a run, in SI units.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Ride {
    /// Wk-weighted RMS vertical acceleration of the body at the CG, m/s^2 (ISO 2631-1).
    pub rms_accel_wk_mps2: f64,
    /// Its crest factor (peak over RMS; ISO 2631-1 takes RMS as enough below 9), or none on a
    /// run with no vertical motion.
    pub crest_factor_wk: Option<f64>,
    /// Wk-weighted vibration dose value, m/s^1.75.
    pub vdv_wk: f64,
    /// We-weighted RMS roll acceleration of the body, rad/s^2.
    pub rms_roll_accel_we: f64,
    /// Per wheel (FL, FR, RL, RR): the dynamic load coefficient, the standard deviation of the
    /// vertical load over the static load.
    pub dynamic_load_coefficient: [f64; 4],
    /// The largest of them.
    pub dynamic_load_coefficient_max: f64,
    /// Per wheel: the time spent below [`UNLOADED_FRACTION`] of the static load, s.
    pub time_unloaded_s: [f64; 4],
    /// The same vertical comfort at each seat of the vehicle file ([`Ride::at_seats`]); empty
    /// until asked for.
    pub seats: Vec<SeatRide>,
}

/// The vertical ride comfort at one seat.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeatRide {
    /// The seat's name in the vehicle file.
    pub name: String,
    /// Wk-weighted RMS vertical acceleration there, m/s^2.
    pub rms_accel_wk_mps2: f64,
    /// Wk-weighted vibration dose value there, m/s^1.75.
    pub vdv_wk: f64,
}

impl Ride {
    /// The ride of `samples` (one per step, evenly spaced) of a car with `static_loads` (N per
    /// wheel). Refused when the step is too coarse for the weighting filters.
    pub fn of(samples: &[Sample], static_loads: [f64; 4]) -> Result<Self, WeightingError> {
        let dt = match samples {
            [a, b, ..] => b.time - a.time,
            _ => return Err(WeightingError::BadStep { dt_s: 0.0 }),
        };
        let mut wk = WeightingFilter::new(Weighting::Wk, dt)?;
        let mut we = WeightingFilter::new(Weighting::We, dt)?;
        let (mut vertical, mut roll) = (RideStats::new(dt)?, RideStats::new(dt)?);
        let (mut sum, mut sum_sq, mut unloaded) = ([0.0; 4], [0.0; 4], [0.0; 4]);
        for s in samples {
            vertical.push(wk.filter(s.out.heave_accel));
            roll.push(we.filter(s.out.roll_accel));
            for k in 0..4 {
                // Relative to the static load, so that the sums stay small.
                let dev = s.out.wheel_load[k] - static_loads[k];
                sum[k] += dev;
                sum_sq[k] += dev * dev;
                if s.out.wheel_load[k] < UNLOADED_FRACTION * static_loads[k] {
                    unloaded[k] += dt;
                }
            }
        }
        let n = samples.len() as f64;
        let dlc: [f64; 4] = std::array::from_fn(|k| {
            let mean = sum[k] / n;
            (sum_sq[k] / n - mean * mean).max(0.0).sqrt() / static_loads[k]
        });
        Ok(Self {
            rms_accel_wk_mps2: vertical.rms(),
            crest_factor_wk: vertical.crest_factor(),
            vdv_wk: vertical.vdv(),
            rms_roll_accel_we: roll.rms(),
            dynamic_load_coefficient: dlc,
            dynamic_load_coefficient_max: dlc.iter().copied().fold(0.0, f64::max),
            time_unloaded_s: unloaded,
            seats: Vec::new(),
        })
    }

    /// The ride with the vertical comfort at `seats` too: the body's vertical acceleration at
    /// a seat (x ahead of the CG, y left of it) is `heave + y roll + x pitch` accelerations.
    pub fn at_seats(mut self, samples: &[Sample], seats: &[Seat]) -> Result<Self, WeightingError> {
        let dt = match samples {
            [a, b, ..] => b.time - a.time,
            _ => return Err(WeightingError::BadStep { dt_s: 0.0 }),
        };
        for seat in seats {
            let mut wk = WeightingFilter::new(Weighting::Wk, dt)?;
            let mut stats = RideStats::new(dt)?;
            for s in samples {
                let o = &s.out;
                stats.push(
                    wk.filter(o.heave_accel + seat.y_m * o.roll_accel + seat.x_m * o.pitch_accel),
                );
            }
            self.seats.push(SeatRide {
                name: seat.name.clone(),
                rms_accel_wk_mps2: stats.rms(),
                vdv_wk: stats.vdv(),
            });
        }
        Ok(self)
    }

    /// The ride as a bench engineer reads it.
    pub fn text(&self) -> String {
        let mut t = String::new();
        let crest = self
            .crest_factor_wk
            .map_or("none".to_string(), |c| format!("{c:.2}"));
        let _ = writeln!(
            t,
            "ride (ISO 2631-1)     Wk RMS {:.3} m/s^2 at the CG, crest factor {crest}, VDV {:.3} \
             m/s^1.75; We RMS roll {:.4} rad/s^2",
            self.rms_accel_wk_mps2, self.vdv_wk, self.rms_roll_accel_we
        );
        for s in &self.seats {
            let _ = writeln!(
                t,
                "  at the {:<12}     Wk RMS {:.3} m/s^2, VDV {:.3} m/s^1.75",
                s.name, s.rms_accel_wk_mps2, s.vdv_wk
            );
        }
        let per_wheel: Vec<String> = WHEEL_NAMES
            .iter()
            .zip(self.dynamic_load_coefficient)
            .zip(self.time_unloaded_s)
            .map(|((n, d), u)| format!("{n} {d:.3} ({u:.2} s)"))
            .collect();
        let _ = writeln!(
            t,
            "dynamic load coeff.   {} (time below {:.0} % of static load)",
            per_wheel.join(", "),
            UNLOADED_FRACTION * 100.0
        );
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Outputs;

    /// 10 s at 1 ms of a body that heaves, rolls and pitches at 2, 1.5 and 3 Hz.
    fn samples() -> Vec<Sample> {
        (0..10_000)
            .map(|k| {
                let t = k as f64 * 1e-3;
                let w = |f: f64| (2.0 * std::f64::consts::PI * f * t).sin();
                Sample {
                    time: t,
                    out: Outputs {
                        heave_accel: w(2.0),
                        roll_accel: 0.5 * w(1.5),
                        pitch_accel: 0.3 * w(3.0),
                        wheel_load: [4000.0; 4],
                        ..Default::default()
                    },
                }
            })
            .collect()
    }

    #[test]
    fn a_seat_feels_the_heave_and_its_share_of_roll_and_pitch() {
        let s = samples();
        let seat = |name: &str, x_m: f64, y_m: f64| Seat {
            name: name.into(),
            x_m,
            y_m,
        };
        let ride = Ride::of(&s, [4000.0; 4])
            .unwrap()
            .at_seats(
                &s,
                &[seat("at the CG", 0.0, 0.0), seat("rear left", -1.0, 0.4)],
            )
            .unwrap();
        // At the CG the seat's figure is the CG's, bit for bit.
        assert_eq!(ride.seats[0].rms_accel_wk_mps2, ride.rms_accel_wk_mps2);
        assert_eq!(ride.seats[0].vdv_wk, ride.vdv_wk);
        // Off it, the uncorrelated roll and pitch add to the heave's mean square.
        assert!(ride.seats[1].rms_accel_wk_mps2 > ride.rms_accel_wk_mps2);
        assert_eq!(ride.seats[1].name, "rear left");
        assert!(ride.text().contains("at the rear left"));
    }
}
