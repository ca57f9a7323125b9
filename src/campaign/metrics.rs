//! The metrics a case's expectations bound: measured on the plant's own record of the run (the
//! vehicle as it really moved, not as a faulted sensor reported it), the frames on the bus, and
//! the ECU's round trips. Each can be taken over a window of model time.

use serde::{Deserialize, Serialize};

use crate::bus::FaultBits;
use crate::model::Seat;
use crate::rt::Percentiles;
use crate::sim::{Ride, Sample, Summary};

/// What kind of value a metric has, which decides the bounds it takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MetricKind {
    /// A number: `min`, `max`, `below_case`, `not_above_case`.
    Number,
    /// Text: `equals`.
    Text,
    /// A set of plant faults: `includes`, `excludes`.
    Faults,
    /// A number measured against another case (`against`): `min`, `max`.
    Difference,
}

/// The ride metrics ([`crate::sim::Ride`]), in the order of its fields: Wk RMS, Wk VDV, We
/// roll RMS, the largest dynamic load coefficient, then the largest Wk RMS at the vehicle
/// file's seats. All but the dynamic load coefficient need the body's accelerations, that one
/// the wheel loads.
pub const RIDE_METRICS: [&str; 5] = [
    "rms_accel_wk_mps2",
    "vdv_wk",
    "rms_roll_accel_we",
    "dynamic_load_coefficient_max",
    "max_seat_rms_accel_wk_mps2",
];

/// Every metric: name (with its unit), kind, what it is.
pub const METRICS: [(&str, MetricKind, &str); 37] = [
    ("max_roll_deg", MetricKind::Number, "largest |roll angle|"),
    (
        "max_roll_rate_dps",
        MetricKind::Number,
        "largest |roll rate|",
    ),
    (
        "min_wheel_load_n",
        MetricKind::Number,
        "lowest vertical tyre load of any wheel",
    ),
    (
        "min_wheel_load_wheel",
        MetricKind::Text,
        "the wheel of min_wheel_load_n (FL, FR, RL, RR)",
    ),
    (
        "max_ltr_front",
        MetricKind::Number,
        "largest |load transfer ratio| of the front axle",
    ),
    (
        "max_ltr_rear",
        MetricKind::Number,
        "largest |load transfer ratio| of the rear axle",
    ),
    (
        "lift_off_s",
        MetricKind::Number,
        "time with at least one wheel off the road",
    ),
    (
        "max_lateral_accel_mps2",
        MetricKind::Number,
        "largest |lateral acceleration|",
    ),
    (
        "final_x_m",
        MetricKind::Number,
        "ground position X at the window's end",
    ),
    (
        "final_y_m",
        MetricKind::Number,
        "ground position Y at the window's end",
    ),
    (
        "abar_cmd_rate_hz",
        MetricKind::Number,
        "ABAR_CMD frames on the bus per second",
    ),
    (
        "max_bar_torque_nm",
        MetricKind::Number,
        "largest |bar torque delivered| of either axle",
    ),
    (
        "first_abar_cmd_s",
        MetricKind::Number,
        "model time of the first ABAR_CMD (inf: none)",
    ),
    (
        "plant_faults",
        MetricKind::Faults,
        "fault bits the plant raised",
    ),
    (
        "rejected_frames",
        MetricKind::Number,
        "frames the plant rejected, all kinds",
    ),
    (
        "rejected_flood",
        MetricKind::Number,
        "frames rejected as Flood",
    ),
    (
        "rejected_bad_checksum",
        MetricKind::Number,
        "frames rejected as BadChecksum",
    ),
    (
        "rejected_counter_jump",
        MetricKind::Number,
        "frames rejected as CounterJump",
    ),
    (
        "rejected_counter_frozen",
        MetricKind::Number,
        "frames rejected as CounterFrozen",
    ),
    (
        "rejected_out_of_range",
        MetricKind::Number,
        "frames rejected as OutOfRange",
    ),
    (
        "ecu_message_timeouts",
        MetricKind::Number,
        "times one of the ECU's own messages ([ecu] of the bus profile) went missing for its timeout",
    ),
    (
        "ecu_message_rejected",
        MetricKind::Number,
        "frames of the ECU's own messages the plant rejected, all kinds",
    ),
    (
        "ecu_message_rejected_flood",
        MetricKind::Number,
        "frames of the ECU's own messages rejected as Flood",
    ),
    (
        "ecu_message_rejected_wrong_dlc",
        MetricKind::Number,
        "frames of the ECU's own messages rejected as WrongDlc",
    ),
    (
        "ecu_message_rejected_bad_checksum",
        MetricKind::Number,
        "frames of the ECU's own messages rejected as BadChecksum",
    ),
    (
        "ecu_message_rejected_counter_jump",
        MetricKind::Number,
        "frames of the ECU's own messages rejected as CounterJump",
    ),
    (
        "ecu_message_rejected_counter_frozen",
        MetricKind::Number,
        "frames of the ECU's own messages rejected as CounterFrozen",
    ),
    (
        "round_trip_p50_us",
        MetricKind::Number,
        "STEER_CMD round trip, median",
    ),
    (
        "round_trip_p99_us",
        MetricKind::Number,
        "STEER_CMD round trip, 99th percentile",
    ),
    (
        "rolled_over",
        MetricKind::Number,
        "1 when the car rolled over (the plant's own check, every step), else 0",
    ),
    (
        "rolled_over_at_s",
        MetricKind::Number,
        "model time the car rolled over (inf: it did not)",
    ),
    (
        "rms_accel_wk_mps2",
        MetricKind::Number,
        "ISO 2631-1 Wk-weighted RMS vertical body acceleration at the CG, m/s^2 (ride comfort)",
    ),
    (
        "vdv_wk",
        MetricKind::Number,
        "Wk-weighted vibration dose value of the vertical body acceleration, m/s^1.75",
    ),
    (
        "rms_roll_accel_we",
        MetricKind::Number,
        "ISO 2631-1 We-weighted RMS roll acceleration of the body, rad/s^2",
    ),
    (
        "dynamic_load_coefficient_max",
        MetricKind::Number,
        "largest wheel's std of vertical load over its static load (at the run's start), the road holding",
    ),
    (
        "max_seat_rms_accel_wk_mps2",
        MetricKind::Number,
        "largest Wk-weighted RMS vertical acceleration at the vehicle file's [[seats]], m/s^2",
    ),
    (
        "max_roll_diff_deg",
        MetricKind::Difference,
        "largest |roll - roll of `against`| at equal times",
    ),
];

/// The kind of metric `name`, if it is one.
pub fn kind_of(name: &str) -> Option<MetricKind> {
    METRICS.iter().find(|(n, _, _)| *n == name).map(|m| m.1)
}

/// What a case's run left to measure.
#[derive(Debug, Clone)]
pub struct RunRecord {
    /// The plant's outputs after each model step, with their model times (first at 0).
    pub samples: Vec<Sample>,
    /// The model times of the ABAR_CMD frames on the bus, s.
    pub abar_times_s: Vec<f64>,
    /// Every fault bit the plant raised.
    pub faults: FaultBits,
    /// Frames the plant rejected, by kind name (`RejectKind::name`).
    pub rejected: Vec<(String, u64)>,
    /// Timeouts per supervised input message, by name (from the bus: none, as the status
    /// frames do not say which message timed out).
    pub timeouts: Vec<(String, u64)>,
    /// Times one of the ECU's own messages (`[ecu]`) went missing, all of them together.
    pub ecu_timeouts: u64,
    /// Frames of the ECU's own messages rejected, by kind name (`RejectKind::name`).
    pub ecu_rejected: Vec<(String, u64)>,
    /// The ECU's STEER_CMD round trips, us.
    pub round_trip_us: Percentiles,
    /// The vehicle's rollover roll angle, rad.
    pub rollover_roll_rad: f64,
    /// The vehicle file's seats (for the seat ride metric).
    pub seats: Vec<Seat>,
    /// When the plant raised Rollover, model time s: its own check on every step, which the
    /// samples can miss (the step that rolls over freezes the plant; a recording at a lower rate
    /// falls between). From the bus, the time of the first status frame that carried it.
    pub rolled_over_at_s: Option<f64>,
    /// Metrics this record cannot give, each with why (a run measured from the bus: the plant's
    /// rejection counts, quantities the profile does not carry): they measure nothing.
    pub unmeasured: Vec<(String, String)>,
}

/// The `rejected_<kind>` metrics and the rejection kind (`RejectKind::name`) each counts.
pub const REJECTED: [(&str, &str); 5] = [
    ("rejected_flood", "Flood"),
    ("rejected_bad_checksum", "BadChecksum"),
    ("rejected_counter_jump", "CounterJump"),
    ("rejected_counter_frozen", "CounterFrozen"),
    ("rejected_out_of_range", "OutOfRange"),
];

/// The `ecu_message_rejected_<kind>` metrics and the rejection kind (`RejectKind::name`) each
/// counts.
pub const ECU_REJECTED: [(&str, &str); 5] = [
    ("ecu_message_rejected_flood", "Flood"),
    ("ecu_message_rejected_wrong_dlc", "WrongDlc"),
    ("ecu_message_rejected_bad_checksum", "BadChecksum"),
    ("ecu_message_rejected_counter_jump", "CounterJump"),
    ("ecu_message_rejected_counter_frozen", "CounterFrozen"),
];

/// A measured value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Value {
    /// A number.
    Number(f64),
    /// Text.
    Text(String),
    /// Fault names.
    Faults(Vec<String>),
}

impl std::fmt::Display for Value {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Value::Number(x) if x.is_infinite() => write!(f, "none"),
            Value::Number(x) => write!(f, "{}", round(*x)),
            Value::Text(t) => f.write_str(t),
            Value::Faults(v) if v.is_empty() => f.write_str("none"),
            Value::Faults(v) => f.write_str(&v.join("|")),
        }
    }
}

/// Four significant digits past the decimal point, for reports.
fn round(x: f64) -> f64 {
    (x * 1e4).round() / 1e4
}

impl RunRecord {
    /// The samples with model time in `[from_s, to_s]`.
    fn window(&self, from_s: f64, to_s: f64) -> &[Sample] {
        let start = self.samples.partition_point(|s| s.time < from_s - 1e-9);
        let end = self.samples.partition_point(|s| s.time <= to_s + 1e-9);
        &self.samples[start..end.max(start)]
    }

    /// Metric `name` over `[from_s, to_s]`; `against` is the other case's record for a
    /// difference metric. Not measured, with why: an unknown metric, an empty window, a metric
    /// this record cannot give.
    pub fn measure(
        &self,
        name: &str,
        from_s: f64,
        to_s: f64,
        against: Option<&RunRecord>,
    ) -> Result<Value, String> {
        if let Some((_, why)) = self.unmeasured.iter().find(|(m, _)| m == name) {
            return Err(why.clone());
        }
        let w = self.window(from_s, to_s);
        if w.is_empty() {
            return Err(format!(
                "no sample in [{from_s}, {to_s}] s (the run has {} samples)",
                self.samples.len()
            ));
        }
        let s = Summary::of_vehicle(w, self.rollover_roll_rad);
        let max_abs =
            |f: &dyn Fn(&Sample) -> f64| w.iter().map(f).fold(0.0, |a: f64, x| a.max(x.abs()));
        let dt = if w.len() > 1 {
            (w[w.len() - 1].time - w[0].time) / (w.len() - 1) as f64
        } else {
            0.0
        };
        let abar: Vec<f64> = self
            .abar_times_s
            .iter()
            .copied()
            .filter(|t| (from_s..=to_s).contains(t))
            .collect();
        let rejected = |kind: &str| {
            self.rejected
                .iter()
                .filter(|(k, _)| kind.is_empty() || k == kind)
                .map(|(_, n)| *n as f64)
                .sum::<f64>()
        };
        let ecu_rejected = |kind: &str| {
            self.ecu_rejected
                .iter()
                .filter(|(k, _)| kind.is_empty() || k == kind)
                .map(|(_, n)| *n as f64)
                .sum::<f64>()
        };
        // A rolled-over plant stays frozen: a rollover before the window's end is one in it.
        let from_plant = self.rolled_over_at_s.filter(|&t| t <= to_s + 1e-9);
        let rolled_over_at = match (from_plant, s.rolled_over_at_s) {
            (Some(p), Some(r)) => Some(p.min(r)),
            (p, r) => p.or(r),
        };
        let n = Value::Number;
        Ok(match name {
            "max_roll_deg" => n(s.max_roll_deg),
            "max_roll_rate_dps" => n(max_abs(&|x| x.out.roll_rate).to_degrees()),
            "min_wheel_load_n" => n(s.min_wheel_load.load_n),
            "min_wheel_load_wheel" => Value::Text(s.min_wheel_load.wheel.to_owned()),
            "max_ltr_front" => n(s.max_load_transfer_ratio[0]),
            "max_ltr_rear" => n(s.max_load_transfer_ratio[1]),
            "lift_off_s" => n(w
                .iter()
                .filter(|x| x.out.wheel_lifted().iter().any(|&l| l))
                .count() as f64
                * dt),
            "max_lateral_accel_mps2" => n(s.max_lateral_accel_mps2),
            "final_x_m" => n(s.final_position_m[0]),
            "final_y_m" => n(s.final_position_m[1]),
            "abar_cmd_rate_hz" => n(abar.len() as f64 / (to_s - from_s).max(1e-9)),
            "max_bar_torque_nm" => {
                n(max_abs(&|x| x.out.bar_torque[0]).max(max_abs(&|x| x.out.bar_torque[1])))
            }
            "first_abar_cmd_s" => n(abar.first().copied().unwrap_or(f64::INFINITY)),
            "plant_faults" => Value::Faults(self.faults.names()),
            "rejected_frames" => n(rejected("")),
            m if let Some((_, kind)) = REJECTED.iter().find(|(r, _)| *r == m) => n(rejected(kind)),
            "ecu_message_timeouts" => n(self.ecu_timeouts as f64),
            "ecu_message_rejected" => n(ecu_rejected("")),
            m if let Some((_, kind)) = ECU_REJECTED.iter().find(|(r, _)| *r == m) => {
                n(ecu_rejected(kind))
            }
            "round_trip_p50_us" => n(self.round_trip_us.p50),
            "round_trip_p99_us" => n(self.round_trip_us.p99),
            "rolled_over" => n(if rolled_over_at.is_some() { 1.0 } else { 0.0 }),
            "rolled_over_at_s" => n(rolled_over_at.unwrap_or(f64::INFINITY)),
            m if let Some(k) = RIDE_METRICS.iter().position(|r| *r == m) => {
                if k == 4 && self.seats.is_empty() {
                    return Err("the vehicle file has no [[seats]]".into());
                }
                let ride = Ride::of(w, self.samples[0].out.wheel_load)
                    .and_then(|r| r.at_seats(w, &self.seats))
                    .map_err(|e| e.to_string())?;
                let seat = ride
                    .seats
                    .iter()
                    .map(|s| s.rms_accel_wk_mps2)
                    .fold(0.0, f64::max);
                n([
                    ride.rms_accel_wk_mps2,
                    ride.vdv_wk,
                    ride.rms_roll_accel_we,
                    ride.dynamic_load_coefficient_max,
                    seat,
                ][k])
            }
            "max_roll_diff_deg" => {
                let other = against
                    .ok_or("the case it is measured against did not run")?
                    .window(from_s, to_s);
                n(w.iter()
                    .zip(other)
                    .map(|(a, b)| (a.out.roll - b.out.roll).abs())
                    .fold(0.0, f64::max)
                    .to_degrees())
            }
            _ => return Err(format!("no metric {name}")),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Outputs;

    fn record(rolls_deg: &[f64]) -> RunRecord {
        RunRecord {
            samples: rolls_deg
                .iter()
                .enumerate()
                .map(|(k, r)| {
                    let out = Outputs {
                        roll: r.to_radians(),
                        wheel_load: [4000.0; 4],
                        ..Default::default()
                    };
                    Sample {
                        time: k as f64 * 0.1,
                        out,
                    }
                })
                .collect(),
            abar_times_s: vec![0.05, 0.15, 0.25],
            faults: FaultBits::COMMAND_TIMEOUT | FaultBits::INJECTED_FAULT,
            rejected: vec![("Flood".into(), 2), ("CounterJump".into(), 1)],
            ecu_timeouts: 2,
            ecu_rejected: vec![("BadChecksum".into(), 3), ("CounterJump".into(), 4)],
            round_trip_us: Percentiles::default(),
            rollover_roll_rad: 30f64.to_radians(),
            seats: vec![Seat {
                name: "driver".into(),
                x_m: 0.0,
                y_m: 0.4,
            }],
            rolled_over_at_s: None,
            timeouts: Vec::new(),
            unmeasured: Vec::new(),
        }
    }

    #[test]
    fn metrics_over_windows_and_against_another_run() {
        let a = record(&[0.0, 1.0, -3.0, 2.0, 0.5]);
        let b = record(&[0.0, 1.0, -2.0, 2.0, 0.0]);
        let num = |v: Result<Value, String>| match v {
            Ok(Value::Number(x)) => x,
            other => panic!("{other:?}"),
        };
        assert!((num(a.measure("max_roll_deg", 0.0, 0.4, None)) - 3.0).abs() < 1e-9);
        assert!((num(a.measure("max_roll_deg", 0.25, 0.4, None)) - 2.0).abs() < 1e-9);
        assert!((num(a.measure("max_roll_diff_deg", 0.0, 0.4, Some(&b))) - 1.0).abs() < 1e-9);
        assert!((num(a.measure("max_roll_diff_deg", 0.3, 0.4, Some(&b))) - 0.5).abs() < 1e-9);
        assert!((num(a.measure("abar_cmd_rate_hz", 0.0, 0.2, None)) - 10.0).abs() < 1e-9);
        assert_eq!(num(a.measure("rejected_frames", 0.0, 0.4, None)), 3.0);
        // The ECU's own messages are counted apart from the commands.
        assert_eq!(num(a.measure("ecu_message_timeouts", 0.0, 0.4, None)), 2.0);
        assert_eq!(num(a.measure("ecu_message_rejected", 0.0, 0.4, None)), 7.0);
        assert_eq!(
            num(a.measure("ecu_message_rejected_bad_checksum", 0.0, 0.4, None)),
            3.0
        );
        assert_eq!(
            num(a.measure("ecu_message_rejected_counter_jump", 0.0, 0.4, None)),
            4.0
        );
        assert_eq!(
            num(a.measure("ecu_message_rejected_flood", 0.0, 0.4, None)),
            0.0
        );
        assert_eq!(num(a.measure("rejected_counter_jump", 0.0, 0.4, None)), 1.0);
        assert_eq!(
            a.measure("plant_faults", 0.0, 0.4, None),
            Ok(Value::Faults(vec![
                "CommandTimeout".into(),
                "InjectedFault".into()
            ]))
        );
        assert_eq!(
            a.measure("no_such_metric", 0.0, 0.4, None),
            Err("no metric no_such_metric".into())
        );
        let empty = a.measure("max_roll_deg", 5.0, 6.0, None).unwrap_err();
        assert!(empty.contains("no sample in [5, 6] s"), "{empty}");
        for (name, _, _) in METRICS {
            let v = a.measure(name, 0.0, 0.4, Some(&b));
            if RIDE_METRICS.contains(&name) {
                // A record at 10 Hz is too coarse for the ISO 2631-1 weightings, and says so.
                let why = v.unwrap_err();
                assert!(why.contains("Nyquist frequency of 5 Hz"), "{name}: {why}");
            } else {
                assert!(v.is_ok(), "{name}: {v:?}");
            }
        }
        let mut c = a.clone();
        c.unmeasured
            .push(("rejected_frames".into(), "the bus carries no count".into()));
        assert_eq!(
            c.measure("rejected_frames", 0.0, 0.4, None),
            Err("the bus carries no count".into())
        );
    }
}
