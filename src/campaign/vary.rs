//! Variants of a case (`[case.vary]`): a grid (the product of a list of values per key) or a
//! Monte Carlo sample (`samples = N`, `seed`, a distribution per key), each variant a case of
//! its own with a stable name, and the summary of a varied case's verdicts.
//!
//! ```toml
//! [case.vary]                      # a grid: 3 x 2 = 6 variants
//! speed_kmh = [40, 60, 80]
//! "vehicle.body.sprung_mass_kg" = [1400, 1650]
//! # -> fig5-active[speed_kmh=40,vehicle.body.sprung_mass_kg=1400], ...
//!
//! [case.vary]                      # a sample: 200 variants, fig5-active#0 .. #199
//! samples = 200
//! seed = 7
//! "vehicle.body.sprung_mass_kg" = { uniform = [1300, 1900] }
//! "vehicle.active_bar.time_constant_s" = { normal = [0.02, 0.005] }
//! ```
//!
//! Keys: `speed_kmh`, `bar` (a grid of names), `maneuver.scale` (the steering rule's angles
//! multiplied, held to the steering command's range), `seed` (the faults' noise seed), `road.seed`
//! (every ISO 8608 section of the case's road), `fault.N.from_s` and `fault.N.value` (the
//! case's N-th fault, 0-based), and `vehicle.KEY` for any number of the vehicle file
//! (`rollplant_model::model::param_table`), held to its range. A sampled value is clipped to
//! its key's range; a grid value outside it is refused. The sample is drawn from ChaCha8 seeded
//! with `seed`, sample by sample, key by key in the keys' sorted order: the same variants on
//! every machine.

use std::fmt;

use serde::{Deserialize, Serialize};

/// Most variants a suite may expand to.
pub const MAX_VARIANTS: usize = 100_000;

/// A varied value, as the variant's name and the report give it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Setting {
    /// A number (in the key's unit).
    Number(f64),
    /// A name (`bar`).
    Text(String),
}

impl fmt::Display for Setting {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Setting::Number(x) => write!(f, "{x}"),
            Setting::Text(t) => f.write_str(t),
        }
    }
}

/// Where a variant came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Variant {
    /// The varied case's name in the suite.
    pub of: String,
    /// The variant's index among the case's variants (grid order, or the sample's number).
    pub index: usize,
    /// The varied keys and their values, in the keys' sorted order.
    pub values: Vec<(String, Setting)>,
}

/// One varied case's verdicts, summed up.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct VariedSummary {
    /// The varied case's name in the suite.
    pub case: String,
    /// The keys it varies.
    pub keys: Vec<String>,
    /// Its variants that ran (not those that were not run).
    pub variants: usize,
    /// Those that passed.
    pub passed: usize,
    /// `passed / variants` (0 when none ran).
    pub pass_rate: f64,
    /// The worst variant: the one whose failing or tightest check has the least margin.
    pub worst: Option<Worst>,
    /// Each numeric metric the variants' checks measured, spread over the variants, in the
    /// order the case's checks name them.
    #[serde(default)]
    pub spreads: Vec<MetricSpread>,
}

/// One metric's values over a varied case's variants (those that measured it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetricSpread {
    /// The metric, with its window when it has one, as its checks name it (`max_roll_deg`).
    pub metric: String,
    /// Variants that measured it.
    pub measured: usize,
    /// Variants that failed a check of it.
    pub failed: usize,
    /// Smallest value.
    pub min: f64,
    /// 5th percentile (linear between the sorted values).
    pub p5: f64,
    /// Median.
    pub median: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Largest value.
    pub max: f64,
    /// Mean.
    pub mean: f64,
}

impl MetricSpread {
    /// The spread of `values` (finite; at least one), `failed` of whose variants failed.
    fn of(metric: &str, values: &mut [f64], failed: usize) -> Self {
        values.sort_by(f64::total_cmp);
        Self {
            metric: metric.to_owned(),
            measured: values.len(),
            failed,
            min: values[0],
            p5: quantile(values, 0.05),
            median: quantile(values, 0.5),
            p95: quantile(values, 0.95),
            max: values[values.len() - 1],
            mean: values.iter().sum::<f64>() / values.len() as f64,
        }
    }
}

/// The `q` quantile of `sorted` (not empty), linear between the two nearest ranks (Hyndman and
/// Fan's type 7, numpy's default).
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    let h = (sorted.len() - 1) as f64 * q.clamp(0.0, 1.0);
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// The worst variant of a varied case.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Worst {
    /// Its name.
    pub name: String,
    /// Its varied values.
    pub values: Vec<(String, Setting)>,
    /// Whether it passed.
    pub passed: bool,
    /// Its least-margin check, as `metric = measured, limit` (or why the run did not complete).
    pub check: String,
    /// That check's metric, with its window (empty when the run did not complete).
    #[serde(default)]
    pub metric: String,
    /// That check's margin as a fraction of its bound: positive inside, negative outside (`None`
    /// for a check with no numeric bound, which counts as the worst when it fails).
    pub margin: Option<f64>,
}

/// A check's margin to its numeric bound, as a fraction of the bound (`None`: no numeric bound
/// other than zero, or nothing measured). A bound of zero (`rolled_over <= 0`) has no fraction:
/// such a check is only passed or failed.
pub fn margin(check: &super::Check) -> Option<f64> {
    let x = match &check.measured {
        Some(super::metrics::Value::Number(x)) if x.is_finite() => *x,
        _ => return None,
    };
    let rel = |d: f64, bound: f64| (bound != 0.0).then(|| d / bound.abs());
    let above = check.min.and_then(|m| rel(x - m, m));
    let below = check.max.and_then(|m| rel(m - x, m));
    match (above, below) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

/// Sums up each varied case of `cases` (the results in suite order), in the order the varied
/// cases first appear.
pub fn summarize(cases: &[super::CaseResult]) -> Vec<VariedSummary> {
    let mut out: Vec<VariedSummary> = Vec::new();
    // (score, name) of each summary's worst so far: the least margin, a failure without one
    // below every number.
    let mut worst_score: Vec<f64> = Vec::new();
    // Per summary, each metric's values and how many of them failed a check.
    let mut values: Vec<Vec<(String, Vec<f64>, usize)>> = Vec::new();
    for c in cases {
        let Some(v) = &c.variant else { continue };
        if c.not_run.is_some() {
            continue;
        }
        let k = match out.iter().position(|s| s.case == v.of) {
            Some(k) => k,
            None => {
                out.push(VariedSummary {
                    case: v.of.clone(),
                    keys: v.values.iter().map(|(k, _)| k.clone()).collect(),
                    variants: 0,
                    passed: 0,
                    pass_rate: 0.0,
                    worst: None,
                    spreads: Vec::new(),
                });
                worst_score.push(f64::INFINITY);
                values.push(Vec::new());
                out.len() - 1
            }
        };
        for (j, check) in c.checks.iter().enumerate() {
            // A metric two checks bound (an absolute and a relative bound) counts once.
            let counted = c.checks[..j].iter().any(|o| o.metric == check.metric);
            let Some(super::metrics::Value::Number(x)) = check.measured else {
                continue;
            };
            if counted || !x.is_finite() {
                continue;
            }
            let failing = c
                .checks
                .iter()
                .any(|o| o.metric == check.metric && !o.passed);
            let metrics = &mut values[k];
            match metrics.iter_mut().find(|(m, _, _)| *m == check.metric) {
                Some((_, xs, failed)) => {
                    xs.push(x);
                    *failed += usize::from(failing);
                }
                None => metrics.push((check.metric.clone(), vec![x], usize::from(failing))),
            }
        }
        let s = &mut out[k];
        s.variants += 1;
        s.passed += usize::from(c.passed);
        s.pass_rate = s.passed as f64 / s.variants as f64;
        let (score, check, metric, m) = match &c.incomplete {
            Some(why) => (
                f64::NEG_INFINITY,
                format!("incomplete: {why}"),
                String::new(),
                None,
            ),
            None => c
                .checks
                .iter()
                .map(|k| {
                    let m = margin(k);
                    let score = match (m, k.passed) {
                        (Some(m), _) => m,
                        (None, true) => f64::INFINITY,
                        (None, false) => f64::NEG_INFINITY,
                    };
                    (score, k.line(), k.metric.clone(), m)
                })
                .min_by(|a, b| a.0.total_cmp(&b.0))
                .unwrap_or((f64::INFINITY, String::new(), String::new(), None)),
        };
        if s.worst.is_none() || score < worst_score[k] {
            worst_score[k] = score;
            s.worst = Some(Worst {
                name: c.name.clone(),
                values: v.values.clone(),
                passed: c.passed,
                check,
                metric,
                margin: m,
            });
        }
    }
    for (s, metrics) in out.iter_mut().zip(values) {
        s.spreads = metrics
            .into_iter()
            .map(|(m, mut xs, failed)| MetricSpread::of(&m, &mut xs, failed))
            .collect();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::margin;
    use crate::campaign::Check;
    use crate::campaign::metrics::Value;

    fn check(measured: f64, min: Option<f64>, max: Option<f64>) -> Check {
        Check {
            metric: "m".into(),
            name: "m".into(),
            window_s: None,
            against: None,
            measured: Some(Value::Number(measured)),
            not_measured: None,
            limit: String::new(),
            min,
            max,
            passed: true,
        }
    }

    #[test]
    fn a_margin_is_a_fraction_of_a_nonzero_bound_and_none_of_a_zero_one() {
        assert_eq!(
            margin(&check(6.9, None, Some(5.0))),
            Some(-0.38000000000000006)
        );
        assert_eq!(margin(&check(1500.0, Some(1000.0), None)), Some(0.5));
        // The tighter side of a range.
        assert_eq!(margin(&check(9.0, Some(8.0), Some(10.0))), Some(0.1));
        // `rolled_over <= 0`: passed or failed, no fraction (it printed "+0.0 % of the bound").
        assert_eq!(margin(&check(0.0, None, Some(0.0))), None);
        assert_eq!(margin(&check(1.0, None, Some(0.0))), None);
    }
}
