//! Judging a case: each expectation measured on the run and checked against its bound.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

use super::metrics::{RunRecord, Value};
use super::suite::{Case, Expect};

/// One expectation's outcome.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Check {
    /// The metric, with its window when it has one, e.g. `max_roll_deg [1.7, 3] s`.
    pub metric: String,
    /// The metric's name alone, e.g. `max_roll_deg`.
    pub name: String,
    /// The window it was measured over, `[from, to]` in s, when the expectation gave one (an end
    /// left out is the run's start or end).
    pub window_s: Option<[f64; 2]>,
    /// The case it was measured against (`against`), if any.
    pub against: Option<String>,
    /// What was measured (`None`: see `not_measured`).
    pub measured: Option<Value>,
    /// Why nothing was measured, when nothing was: the window or the compared case had no
    /// samples, or the run cannot give the metric (from the bus: which status bit came up).
    pub not_measured: Option<String>,
    /// The bound, as text: `<= 6`, `>= 1000`, `= RR`, `<= 70 % of fig5-75-passive (8.41)`.
    pub limit: String,
    /// The numeric lower bound the measured value is held to, if any.
    pub min: Option<f64>,
    /// The numeric upper bound the measured value is held to, if any (a relative bound as the
    /// number it came to).
    pub max: Option<f64>,
    /// Whether the bound held.
    pub passed: bool,
}

impl Check {
    /// `metric = measured, limit`, as a JUnit failure message lists it.
    pub fn line(&self) -> String {
        let measured = match (&self.measured, &self.not_measured) {
            (Some(v), _) => v.to_string(),
            (None, Some(why)) => format!("not measured ({why})"),
            (None, None) => "not measured".into(),
        };
        format!("{} = {measured}, limit {}", self.metric, self.limit)
    }
}

/// Judges `case` on `run`; `others` holds the records of the suite's other cases (by name) for
/// relative bounds and differences.
pub fn judge(case: &Case, run: &RunRecord, others: &HashMap<String, RunRecord>) -> Vec<Check> {
    case.expect
        .iter()
        .map(|e| check(e, case.duration_s, run, others))
        .collect()
}

fn check(
    e: &Expect,
    duration_s: f64,
    run: &RunRecord,
    others: &HashMap<String, RunRecord>,
) -> Check {
    let (from, to) = (e.from_s.unwrap_or(0.0), e.to_s.unwrap_or(duration_s));
    let metric = if e.from_s.is_some() || e.to_s.is_some() {
        format!("{} [{from}, {to}] s", e.metric)
    } else {
        e.metric.clone()
    };
    let against = e.against.as_ref().and_then(|c| others.get(c));
    let measured = run.measure(&e.metric, from, to, against);
    let mut check = Check {
        metric,
        name: e.metric.clone(),
        window_s: (e.from_s.is_some() || e.to_s.is_some()).then_some([from, to]),
        against: e.against.clone(),
        measured: measured.clone().ok(),
        not_measured: measured.clone().err(),
        limit: String::new(),
        min: None,
        max: None,
        passed: false,
    };
    let measured = measured.ok();
    if let Some(c) = &e.against {
        check.metric += &format!(" against {c}");
    }
    let number = match &measured {
        Some(Value::Number(x)) => Some(*x),
        _ => None,
    };
    if e.min.is_some() || e.max.is_some() {
        let mut parts = Vec::new();
        let mut ok = number.is_some_and(|x| !x.is_nan());
        if let Some(min) = e.min {
            parts.push(format!(">= {min}"));
            ok &= number.is_some_and(|x| x >= min);
        }
        if let Some(max) = e.max {
            parts.push(format!("<= {max}"));
            ok &= number.is_some_and(|x| x <= max);
        }
        check.limit = parts.join(" and ");
        (check.min, check.max) = (e.min, e.max);
        check.passed = ok;
    } else if let Some(want) = &e.equals {
        check.limit = format!("= {want}");
        check.passed = matches!(&measured, Some(Value::Text(t)) if t == want);
    } else if e.includes.is_some() || e.excludes.is_some() {
        let seen = match &measured {
            Some(Value::Faults(v)) => v.clone(),
            _ => Vec::new(),
        };
        let inc = e.includes.clone().unwrap_or_default();
        let exc = e.excludes.clone().unwrap_or_default();
        let mut parts = Vec::new();
        if !inc.is_empty() {
            parts.push(format!("includes {}", inc.join("|")));
        }
        if !exc.is_empty() {
            parts.push(format!("excludes {}", exc.join("|")));
        }
        check.limit = parts.join(" and ");
        check.passed = measured.is_some()
            && inc.iter().all(|f| seen.contains(f))
            && exc.iter().all(|f| !seen.contains(f));
    } else if let Some(other) = e.below_case.as_ref().or(e.not_above_case.as_ref()) {
        let below = e.below_case.is_some();
        let pct = e.by_percent.unwrap_or(0.0);
        let reference = others
            .get(other)
            .and_then(|r| r.measure(&e.metric, from, to, None).ok())
            .and_then(|v| match v {
                Value::Number(x) => Some(x),
                _ => None,
            });
        let factor = if below {
            1.0 - pct / 100.0
        } else {
            1.0 + pct / 100.0
        };
        match reference {
            Some(r) => {
                let bound = r * factor;
                check.limit = format!(
                    "<= {:.0} % of {other} ({}) = {}",
                    factor * 100.0,
                    Value::Number(r),
                    Value::Number(bound)
                );
                check.max = Some(bound);
                check.passed = number.is_some_and(|x| x <= bound);
            }
            None => {
                check.limit = format!("relative to {other}, which has no value");
            }
        }
    }
    check
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bus::FaultBits;
    use crate::maneuver::SteeringRule;
    use crate::model::{BarMode, Outputs};
    use crate::rt::Percentiles;
    use crate::sim::Sample;

    fn run(max_roll: f64) -> RunRecord {
        RunRecord {
            samples: (0..=10)
                .map(|k| {
                    let out = Outputs {
                        roll: if k == 5 { max_roll.to_radians() } else { 0.0 },
                        wheel_load: [4000.0; 4],
                        ..Default::default()
                    };
                    Sample {
                        time: k as f64 * 0.1,
                        out,
                    }
                })
                .collect(),
            abar_times_s: Vec::new(),
            faults: FaultBits::COMMAND_TIMEOUT,
            rejected: Vec::new(),
            ecu_timeouts: 0,
            ecu_rejected: Vec::new(),
            round_trip_us: Percentiles::default(),
            rollover_roll_rad: 0.5,
            seats: Vec::new(),
            rolled_over_at_s: None,
            timeouts: Vec::new(),
            unmeasured: Vec::new(),
        }
    }

    fn expect(toml_line: &str) -> Expect {
        toml::from_str(toml_line).unwrap()
    }

    fn case(expect: Vec<Expect>) -> Case {
        Case {
            name: "c".into(),
            rule: SteeringRule::load("paper-fig5").unwrap(),
            speed_kmh: 75.0,
            bar: BarMode::Active,
            duration_s: 1.0,
            road: None,
            seed: 0,
            faults: Vec::new(),
            expect,
            vehicle: Vec::new(),
            variant: None,
        }
    }

    #[test]
    fn bounds_pass_and_fail_with_the_measured_value_named() {
        let mut others = HashMap::new();
        others.insert("passive".to_owned(), run(8.0));
        let c = case(vec![
            expect("metric = 'max_roll_deg'\nmax = 5.0"),
            expect("metric = 'max_roll_deg'\nmax = 3.0"),
            expect("metric = 'max_roll_deg'\nbelow_case = 'passive'\nby_percent = 30"),
            expect("metric = 'max_roll_deg'\nbelow_case = 'passive'\nby_percent = 60"),
            expect("metric = 'plant_faults'\nexcludes = ['Rollover']"),
            expect("metric = 'plant_faults'\nexcludes = ['CommandTimeout']"),
            expect("metric = 'min_wheel_load_wheel'\nequals = 'FL'"),
            expect("metric = 'max_roll_diff_deg'\nagainst = 'passive'\nmax = 4.5"),
            expect("metric = 'max_roll_deg'\nfrom_s = 0.6\nmax = 0.1"),
        ]);
        let checks = judge(&c, &run(4.0), &others);
        let passed: Vec<bool> = checks.iter().map(|c| c.passed).collect();
        assert_eq!(
            passed,
            [true, false, true, false, true, false, true, true, true],
            "{checks:#?}"
        );
        assert_eq!(checks[1].line(), "max_roll_deg = 4, limit <= 3");
        assert!(
            checks[3].line().contains("<= 40 % of passive (8) = 3.2"),
            "{}",
            checks[3].line()
        );
        // What a plot draws: the bounds as numbers, over the window when there is one.
        let bounds = |k: usize| {
            (
                checks[k].name.as_str(),
                checks[k].window_s,
                checks[k].min,
                checks[k].max,
            )
        };
        assert_eq!(bounds(0), ("max_roll_deg", None, None, Some(5.0)));
        assert_eq!(bounds(3).3.map(|b| (b * 1e9).round()), Some(3.2e9));
        assert_eq!(bounds(4), ("plant_faults", None, None, None));
        assert_eq!(
            bounds(8),
            ("max_roll_deg", Some([0.6, 1.0]), None, Some(0.1))
        );
        assert_eq!(checks[7].against.as_deref(), Some("passive"));
    }
}
