//! Knowing the vehicle: its linear modes at straight driving, its steady-state cornering, and
//! closed-form estimates to hold both against (`rollplant analyze`).
//!
//! Built on the model ([`crate::model::Vehicle::linearize`]: A and B by central differences,
//! eigen-decomposition with nalgebra), Newton's method for the steady states, and closed forms
//! computed from the parameter file alone ([`closed_form`]). Nothing below this room imports
//! it.

pub mod closed_form;
mod cornering;
mod modes;
mod plots;
pub mod ride;
pub mod steady_state;
mod text;

pub use cornering::{Cornering, LINEAR_RANGE_G, LiftOff, LoadTransfer, SteadyRow};
pub use modes::{ModeRow, Rk4Stability, modes};
pub use plots::write_plots;

use crate::model::{BarMode, BarTravel, Vehicle};
use serde::Serialize;

/// Everything `rollplant analyze` says about one vehicle.
#[derive(Debug, Clone, Serialize)]
pub struct VehicleAnalysis {
    /// The parameter file (or the name of the embedded one).
    pub vehicle: String,
    /// Which reading of the bar it uses.
    pub bar_travel: BarTravel,
    /// Speed of the analysis, km/h.
    pub speed_kmh: f64,
    /// The bar setting analysed (the cornering is also given without a bar).
    pub bar: BarMode,
    /// The modes at straight driving, slowest first.
    pub modes: Vec<ModeRow>,
    /// RK4 at the given step for these modes.
    pub rk4: Rk4Stability,
    /// Steady-state cornering with the bar setting, then without a bar (if the setting has one).
    pub cornering: Vec<Cornering>,
    /// The single-track estimates at this speed.
    pub single_track: closed_form::SingleTrack,
    /// Static stability factor T / (2 h), g.
    pub static_stability_factor_g: f64,
    /// The ride at straight driving with the bar setting, then without a bar (if it has one).
    pub ride: Vec<RideRow>,
    /// The vehicle's g, m/s^2 (for plotting in g).
    #[serde(skip)]
    pub gravity_mps2: f64,
}

/// An analysis that could not be made.
#[derive(Debug, thiserror::Error)]
pub enum AnalysisError {
    /// The eigen-solver did not converge or A was not finite.
    #[error("{vehicle}: the modes at {speed_kmh} km/h could not be computed")]
    Modes {
        /// The vehicle.
        vehicle: String,
        /// The speed, km/h.
        speed_kmh: f64,
    },
    /// No steady state even at straight driving.
    #[error("{vehicle}: no steady state at straight driving at {speed_kmh} km/h")]
    SteadyState {
        /// The vehicle.
        vehicle: String,
        /// The speed, km/h.
        speed_kmh: f64,
    },
}

/// Analyses `vehicle` (named `name`) at `speed_kmh` with `bar`, for RK4 at step `dt` (s).
pub fn analyze(
    name: &str,
    vehicle: &Vehicle,
    speed_kmh: f64,
    bar: BarMode,
    dt: f64,
) -> Result<VehicleAnalysis, AnalysisError> {
    let speed = speed_kmh / 3.6;
    let p = vehicle.params();
    let modes_error = || AnalysisError::Modes {
        vehicle: name.to_string(),
        speed_kmh,
    };
    let rows = modes(vehicle, speed, bar).ok_or_else(modes_error)?;
    let plain: Vec<_> = rows.iter().map(|r| r.mode.clone()).collect();
    let rk4 = Rk4Stability::of(&plain, dt).ok_or_else(modes_error)?;
    let bars: &[BarMode] = if bar == BarMode::None {
        &[BarMode::None]
    } else {
        &[bar, BarMode::None]
    };
    let cornering = bars
        .iter()
        .map(|&b| {
            Cornering::of(vehicle, speed, b).ok_or_else(|| AnalysisError::SteadyState {
                vehicle: name.to_string(),
                speed_kmh,
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let ride = bars
        .iter()
        .map(|&b| RideRow::of(vehicle, speed, b))
        .collect();
    Ok(VehicleAnalysis {
        vehicle: name.to_string(),
        bar_travel: p.stabilizer_bar.travel,
        speed_kmh,
        bar,
        modes: rows,
        rk4,
        cornering,
        single_track: closed_form::single_track(p, speed),
        static_stability_factor_g: closed_form::static_stability_factor(p),
        ride,
        gravity_mps2: p.body.gravity_mps2,
    })
}

/// The ISO 8608 classes the ride is given for.
pub const RIDE_CLASSES: [char; 5] = ['A', 'B', 'C', 'D', 'E'];

/// The ride at straight driving with one bar setting, from the linear model with the road as
/// its input ([`ride::RideModel`]).
#[derive(Debug, Clone, Serialize)]
pub struct RideRow {
    /// The bar setting.
    pub bar: BarMode,
    /// Where the body's vertical acceleration per m of road, all four wheels in phase (a
    /// four-poster rig), peaks, Hz: the body's bounce.
    pub heave_peak_hz: f64,
    /// Where a wheel's dynamic load per m of road under it peaks, Hz: wheel hop, front and rear.
    pub wheel_hop_peak_hz: [f64; 2],
    /// The weighted RMS the linear model expects on each class of [`RIDE_CLASSES`] at the
    /// analysis speed (the class mean, the default band and waviness, coherent tracks the
    /// car's front track apart).
    pub expected: Vec<ExpectedRide>,
    /// The frequency responses of [`BODE_LINES`] on [`BODE_POINTS`] frequencies spaced
    /// evenly in log from [`BODE_HZ`]`.0` to `.1`: (f in Hz, |H|), for the plot.
    #[serde(skip)]
    pub bode: Vec<Vec<(f64, f64)>>,
}

/// What the ride's Bode plot draws (the road inputs of a four-poster rig, no wheelbase delay):
/// title, unit of |H|.
pub const BODE_LINES: [(&str, &str); 4] = [
    (
        "Body heave acceleration, four wheels in phase",
        "(m/s^2) per m",
    ),
    (
        "Body roll acceleration, left wheels up and right wheels down by half",
        "(rad/s^2) per m",
    ),
    (
        "Front left suspension travel, the front left wheel's road alone",
        "m per m",
    ),
    (
        "Front left wheel load, the front left wheel's road alone",
        "N per m",
    ),
];

/// The Bode plot's band, Hz.
pub const BODE_HZ: (f64, f64) = (0.3, 30.0);

/// The Bode plot's frequencies.
pub const BODE_POINTS: usize = 240;

/// The ride the linear model expects on one ISO 8608 class.
#[derive(Debug, Clone, Serialize)]
pub struct ExpectedRide {
    /// The class.
    pub class: char,
    /// ISO 2631-1 Wk-weighted RMS vertical acceleration at the CG, m/s^2.
    pub rms_accel_wk_mps2: f64,
    /// We-weighted RMS roll acceleration, rad/s^2.
    pub rms_roll_accel_we: f64,
}

impl RideRow {
    fn of(vehicle: &Vehicle, speed: f64, bar: BarMode) -> Self {
        use ride::{RideModel, RideOutput, peak_hz};
        let model = RideModel::of(vehicle, speed, bar);
        let m = &model;
        let in_phase = |f: f64| {
            m.response(&[RideOutput::HeaveAccel], f)
                .map_or(0.0, |h| h[0].iter().sum::<nalgebra::Complex<f64>>().norm())
        };
        let load = |k: usize| {
            move |f: f64| {
                m.response(&[RideOutput::WheelLoad(k)], f)
                    .map_or(0.0, |h| h[0][k].norm())
            }
        };
        let track_width_m = 2.0 * vehicle.params().front.half_track_m;
        let expected = RIDE_CLASSES
            .iter()
            .map(|&class| {
                let mut road =
                    crate::road::iso8608::Iso8608::of_class(class, 1).expect("a class of A..E");
                road.tracks = crate::road::iso8608::Tracks::Coherent { track_width_m };
                let rms = |o, w| m.expected_rms(o, &road, Some(w), 4000);
                ExpectedRide {
                    class,
                    rms_accel_wk_mps2: rms(
                        RideOutput::HeaveAccel,
                        crate::sim::weighting::Weighting::Wk,
                    ),
                    rms_roll_accel_we: rms(
                        RideOutput::RollAccel,
                        crate::sim::weighting::Weighting::We,
                    ),
                }
            })
            .collect();
        let bode = {
            use nalgebra::Complex;
            let outputs = [
                RideOutput::HeaveAccel,
                RideOutput::RollAccel,
                RideOutput::SuspensionTravel(0),
                RideOutput::WheelLoad(0),
            ];
            // Per output, the weights of the four road inputs (FL, FR, RL, RR).
            let inputs = [
                [1.0, 1.0, 1.0, 1.0],
                [0.5, -0.5, 0.5, -0.5],
                [1.0, 0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0, 0.0],
            ];
            let (lo, hi) = (BODE_HZ.0.ln(), BODE_HZ.1.ln());
            let mut lines = vec![Vec::with_capacity(BODE_POINTS); outputs.len()];
            for k in 0..BODE_POINTS {
                let f = (lo + (hi - lo) * k as f64 / (BODE_POINTS - 1) as f64).exp();
                let Some(h) = m.response(&outputs, f) else {
                    continue;
                };
                for (line, (row, weights)) in lines.iter_mut().zip(h.iter().zip(&inputs)) {
                    let sum: Complex<f64> = row.iter().zip(weights).map(|(x, w)| x * *w).sum();
                    line.push((f, sum.norm()));
                }
            }
            lines
        };
        Self {
            bar,
            bode,
            heave_peak_hz: peak_hz(in_phase, 0.5, 4.0, 400),
            wheel_hop_peak_hz: [
                peak_hz(load(0), 4.0, 25.0, 400),
                peak_hz(load(2), 4.0, 25.0, 400),
            ],
            expected,
        }
    }
}

impl VehicleAnalysis {
    /// The report as a bench engineer reads it.
    pub fn text(&self) -> String {
        text::report(self)
    }
}
