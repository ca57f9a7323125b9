//! The figures a run is judged by.

use super::run::Sample;
use crate::model::WHEEL_NAMES;
use serde::Serialize;
use std::fmt::Write;

/// The lowest vertical load any wheel saw in a run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct WheelMin {
    /// Which wheel (FL, FR, RL, RR).
    pub wheel: &'static str,
    /// Its load, N.
    pub load_n: f64,
    /// When, s.
    pub time_s: f64,
}

/// The figures of a [`Summary`] beyond the roll angle: a run measured from a bus that does not
/// carry a figure's quantities has no such figure, and its text leaves it out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Figure {
    /// The largest lateral acceleration.
    LateralAccel,
    /// The wheel loads: the lowest, per wheel, and lift-off.
    WheelLoads,
    /// The load transfer ratios.
    LoadTransfer,
    /// The final position.
    Position,
    /// The final speed.
    Speed,
}

impl Figure {
    /// The figure's name in a report.
    pub fn name(self) -> &'static str {
        match self {
            Self::LateralAccel => "lateral acceleration",
            Self::WheelLoads => "wheel loads",
            Self::LoadTransfer => "load transfer",
            Self::Position => "position",
            Self::Speed => "speed",
        }
    }
}

/// Summary of a run, in the units a bench engineer reads (degrees, N, m/s^2).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Largest |roll angle|, deg.
    pub max_roll_deg: f64,
    /// When it happened, s.
    pub max_roll_time_s: f64,
    /// Lowest wheel load.
    pub min_wheel_load: WheelMin,
    /// Lowest load per wheel (FL, FR, RL, RR), N.
    pub min_load_per_wheel_n: [f64; 4],
    /// Largest |lateral acceleration|, m/s^2.
    pub max_lateral_accel_mps2: f64,
    /// Largest |load transfer ratio| per axle (front, rear).
    pub max_load_transfer_ratio: [f64; 2],
    /// Whether any wheel left the road.
    pub wheel_lift_off: bool,
    /// Final ground position X, Y, m.
    pub final_position_m: [f64; 2],
    /// Final speed, km/h.
    pub final_speed_kmh: f64,
    /// When the car rolled over (roll past the vehicle's `rollover_roll_deg`), s; the run stops
    /// there.
    pub rolled_over_at_s: Option<f64>,
}

impl Summary {
    /// Summarises a run's samples (at least one), rollover judged at the default 30 deg.
    pub fn of(samples: &[Sample]) -> Self {
        Self::of_vehicle(
            samples,
            crate::model::VehicleParams::paper().body.rollover_roll_rad,
        )
    }

    /// [`Summary::of`] with the rollover roll angle of the vehicle that ran, rad.
    pub fn of_vehicle(samples: &[Sample], rollover_roll: f64) -> Self {
        let mut max_roll = (0.0, 0.0);
        let mut min_wheel = [f64::INFINITY; 4];
        let mut min_at = WheelMin {
            wheel: WHEEL_NAMES[0],
            load_n: f64::INFINITY,
            time_s: 0.0,
        };
        let mut max_ay: f64 = 0.0;
        let mut max_ltr = [0.0f64; 2];
        for s in samples {
            let o = &s.out;
            if o.roll.abs() > max_roll.0 {
                max_roll = (o.roll.abs(), s.time);
            }
            for (k, &load) in o.wheel_load.iter().enumerate() {
                min_wheel[k] = min_wheel[k].min(load);
                if load < min_at.load_n {
                    min_at = WheelMin {
                        wheel: WHEEL_NAMES[k],
                        load_n: load,
                        time_s: s.time,
                    };
                }
            }
            max_ay = max_ay.max(o.lateral_accel.abs());
            for i in 0..2 {
                max_ltr[i] = max_ltr[i].max(o.load_transfer_ratio[i].abs());
            }
        }
        let last = &samples.last().expect("a run has samples").out;
        Self {
            max_roll_deg: max_roll.0.to_degrees(),
            max_roll_time_s: max_roll.1,
            min_wheel_load: min_at,
            min_load_per_wheel_n: min_wheel,
            max_lateral_accel_mps2: max_ay,
            max_load_transfer_ratio: max_ltr,
            wheel_lift_off: min_at.load_n <= 0.0,
            final_position_m: [last.x, last.y],
            final_speed_kmh: last.speed * 3.6,
            rolled_over_at_s: samples
                .iter()
                .find(|s| s.out.rolled_over(rollover_roll))
                .map(|s| s.time),
        }
    }

    /// The summary as a bench engineer reads it.
    pub fn text(&self) -> String {
        self.text_without(&[])
    }

    /// [`Summary::text`] without the figures in `unmeasured` (a bus that does not carry them):
    /// what was not measured is named, never shown as a value.
    pub fn text_without(&self, unmeasured: &[Figure]) -> String {
        let s = self;
        let has = |f: Figure| !unmeasured.contains(&f);
        let mut t = String::new();
        if let Some(at) = s.rolled_over_at_s {
            let _ = writeln!(
                t,
                "ROLLED OVER           at {at:.3} s (the run stops there)"
            );
        }
        let _ = writeln!(
            t,
            "max |roll|            {:8.3} deg   at {:.3} s",
            s.max_roll_deg, s.max_roll_time_s
        );
        if has(Figure::WheelLoads) {
            let w = &s.min_wheel_load;
            let _ = writeln!(
                t,
                "min wheel load        {:8.1} N     {} at {:.3} s{}",
                w.load_n,
                w.wheel,
                w.time_s,
                if s.wheel_lift_off {
                    "  (WHEEL LIFT-OFF)"
                } else {
                    ""
                }
            );
            let per_wheel: Vec<String> = WHEEL_NAMES
                .iter()
                .zip(s.min_load_per_wheel_n)
                .map(|(n, l)| format!("{n} {l:.0}"))
                .collect();
            let _ = writeln!(t, "min load per wheel    {} N", per_wheel.join(", "));
        }
        if has(Figure::LateralAccel) {
            let _ = writeln!(
                t,
                "max |lateral accel|   {:8.3} m/s^2 ({:.3} g)",
                s.max_lateral_accel_mps2,
                s.max_lateral_accel_mps2 / 9.81
            );
        }
        if has(Figure::LoadTransfer) {
            let _ = writeln!(
                t,
                "max |load transfer|   front {:.3}, rear {:.3} (1 = lift-off)",
                s.max_load_transfer_ratio[0], s.max_load_transfer_ratio[1]
            );
        }
        let speed = format!("speed {:.2} km/h", s.final_speed_kmh);
        match (has(Figure::Position), has(Figure::Speed)) {
            (true, with_speed) => {
                let _ = writeln!(
                    t,
                    "final position        X {:.2} m, Y {:.2} m{}",
                    s.final_position_m[0],
                    s.final_position_m[1],
                    if with_speed {
                        format!(", {speed}")
                    } else {
                        String::new()
                    }
                );
            }
            (false, true) => {
                let _ = writeln!(t, "final                 {speed}");
            }
            (false, false) => {}
        }
        if !unmeasured.is_empty() {
            let names: Vec<&str> = unmeasured.iter().map(|f| f.name()).collect();
            let _ = writeln!(
                t,
                "not measured          {} (not on this bus)",
                names.join(", ")
            );
        }
        t
    }
}
