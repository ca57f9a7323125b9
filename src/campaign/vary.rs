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
//! Keys: `speed_kmh`, `bar` (a grid of names), `seed` (the faults' noise seed), `road.seed`
//! (every ISO 8608 section of the case's road), `fault.N.from_s` and `fault.N.value` (the
//! case's N-th fault, 0-based), and `vehicle.KEY` for any number of the vehicle file
//! (`rollplant_model::model::param_table`), held to its range. A sampled value is clipped to
//! its key's range; a grid value outside it is refused. The sample is drawn from ChaCha8 seeded
//! with `seed`, sample by sample, key by key in the keys' sorted order: the same variants on
//! every machine.

use std::collections::BTreeMap;
use std::fmt;

use rand::SeedableRng;
use rand::distr::Distribution;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::suite::Case;
use crate::model::BarMode;
use crate::model::limits::SPEED_KMH;
use crate::model::param_table::Parameter;

/// Most variants a suite may expand to.
pub const MAX_VARIANTS: usize = 100_000;

/// A varied value, as the variant's name and the report give it.
#[derive(Debug, Clone, PartialEq, Serialize)]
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
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Variant {
    /// The varied case's name in the suite.
    pub of: String,
    /// The variant's index among the case's variants (grid order, or the sample's number).
    pub index: usize,
    /// The varied keys and their values, in the keys' sorted order.
    pub values: Vec<(String, Setting)>,
}

/// What a key varies.
#[derive(Debug, Clone, Copy)]
pub(super) enum Key {
    Speed,
    Bar,
    Seed,
    RoadSeed,
    FaultFrom(usize),
    FaultValue(usize),
    Vehicle(&'static Parameter),
}

impl Key {
    fn parse(name: &str, case: &Case) -> Result<Key, String> {
        let key = match name {
            "speed_kmh" => Key::Speed,
            "bar" => Key::Bar,
            "seed" => Key::Seed,
            "road.seed" => {
                let Some(road) = &case.road else {
                    return Err("the case has no road".into());
                };
                if !road.spec.sections.iter().any(|s| s.surface == "iso8608") {
                    return Err(format!("{} has no iso8608 section to seed", road.file));
                }
                Key::RoadSeed
            }
            _ => {
                if let Some(rest) = name.strip_prefix("vehicle.") {
                    return Parameter::find(rest).map(Key::Vehicle).ok_or_else(|| {
                        format!(
                            "`{rest}` is not a number of the vehicle file (see \
                             docs or param_table: e.g. body.sprung_mass_kg)"
                        )
                    });
                }
                let fault = name.strip_prefix("fault.").and_then(|r| r.split_once('.'));
                match fault {
                    Some((n, field)) if n.parse::<usize>().is_ok() => {
                        let n: usize = n.parse().unwrap_or(0);
                        if n >= case.faults.len() {
                            return Err(format!(
                                "the case has {} fault{}",
                                case.faults.len(),
                                if case.faults.len() == 1 { "" } else { "s" }
                            ));
                        }
                        match field {
                            "from_s" => Key::FaultFrom(n),
                            "value" => Key::FaultValue(n),
                            _ => return Err("a fault varies by from_s or value".into()),
                        }
                    }
                    _ => {
                        return Err("not a key that varies (speed_kmh, bar, seed, road.seed, \
                             fault.N.from_s, fault.N.value, vehicle.KEY)"
                            .into());
                    }
                }
            }
        };
        Ok(key)
    }

    /// The range a value is held to (a sample is clipped to it), if the key has one.
    fn range(self, case: &Case, dt: f64) -> Option<(f64, f64)> {
        match self {
            Key::Speed => Some((SPEED_KMH.min, SPEED_KMH.max)),
            Key::Seed | Key::RoadSeed => Some((0.0, u32::MAX as f64)),
            Key::FaultFrom(n) => Some((0.0, case.faults[n].0.to_s - dt)),
            Key::Vehicle(p) => Some((p.min, p.max)),
            Key::Bar | Key::FaultValue(_) => None,
        }
    }

    /// Whether the key takes whole numbers (seeds).
    fn whole(self) -> bool {
        matches!(self, Key::Seed | Key::RoadSeed)
    }
}

/// A distribution of a sampled key.
#[derive(Debug, Clone, Copy)]
pub(super) enum Spread {
    Uniform(f64, f64),
    Normal(f64, f64),
}

/// A case's `[case.vary]`, parsed.
#[derive(Debug, Clone)]
pub(super) enum Plan {
    Grid(Vec<(String, Key, Vec<Setting>)>),
    Samples {
        count: usize,
        seed: u64,
        keys: Vec<(String, Key, Spread)>,
    },
}

/// A bad `[case.vary]`: the key under `vary` (empty for the table itself) and why.
pub(super) type VaryError = (String, String);

impl Plan {
    /// Parses `table` for `case` (the case as written, before variation).
    pub(super) fn parse(table: &toml::Table, case: &Case, dt: f64) -> Result<Plan, VaryError> {
        // Dotted keys written bare (`vehicle.body.sprung_mass_kg = [..]`) are nested tables.
        let mut flat = BTreeMap::new();
        flatten("", table, &mut flat);
        let sorted: BTreeMap<&String, &toml::Value> = flat.iter().collect();
        let table = &flat;
        let number = |k: &str, v: &toml::Value| match v {
            toml::Value::Integer(i) => Ok(*i as f64),
            toml::Value::Float(x) if x.is_finite() => Ok(*x),
            _ => Err((k.to_owned(), format!("`{v}` is not a number"))),
        };
        if let Some(samples) = table.get("samples") {
            let count = match samples {
                toml::Value::Integer(n) if *n >= 1 => *n as usize,
                _ => return Err(("samples".into(), "give a whole number >= 1".into())),
            };
            let seed = match table.get("seed") {
                Some(toml::Value::Integer(s)) if *s >= 0 => *s as u64,
                _ => {
                    return Err((
                        "seed".into(),
                        "a sampled vary needs `seed`, a whole number >= 0 (the same seed \
                         gives the same variants)"
                            .into(),
                    ));
                }
            };
            let mut keys = Vec::new();
            for (name, value) in sorted {
                if name == "samples" || name == "seed" {
                    continue;
                }
                let key = Key::parse(name, case).map_err(|r| (name.clone(), r))?;
                if matches!(key, Key::Bar) {
                    return Err((name.clone(), "bar is a name: vary it in a grid".into()));
                }
                let bad = || {
                    (
                        name.clone(),
                        "give a distribution: { uniform = [lo, hi] } or \
                         { normal = [mean, sigma] }"
                            .to_owned(),
                    )
                };
                let toml::Value::Table(t) = value else {
                    return Err(bad());
                };
                let (kind, pair) = t.iter().next().filter(|_| t.len() == 1).ok_or_else(bad)?;
                let pair = match pair {
                    toml::Value::Array(a) if a.len() == 2 => {
                        [number(name, &a[0])?, number(name, &a[1])?]
                    }
                    _ => return Err(bad()),
                };
                let spread = match kind.as_str() {
                    "uniform" if pair[0] <= pair[1] => Spread::Uniform(pair[0], pair[1]),
                    "uniform" => return Err((name.clone(), "uniform needs lo <= hi".into())),
                    "normal" if pair[1] >= 0.0 => Spread::Normal(pair[0], pair[1]),
                    "normal" => return Err((name.clone(), "normal needs sigma >= 0".into())),
                    _ => return Err(bad()),
                };
                if let (Some((lo, hi)), Spread::Uniform(a, b)) = (key.range(case, dt), spread)
                    && (b < lo || a > hi)
                {
                    return Err((
                        name.clone(),
                        format!("[{a}, {b}] lies outside the key's range [{lo}, {hi}]"),
                    ));
                }
                keys.push((name.clone(), key, spread));
            }
            if keys.is_empty() {
                return Err((String::new(), "a sampled vary needs a key to vary".into()));
            }
            return Ok(Plan::Samples { count, seed, keys });
        }
        let mut keys = Vec::new();
        for (name, value) in sorted {
            let key = Key::parse(name, case).map_err(|r| (name.clone(), r))?;
            let toml::Value::Array(list) = value else {
                return Err((
                    name.clone(),
                    "a grid gives a list of values (or write `samples = N` for a sample)".into(),
                ));
            };
            if list.is_empty() {
                return Err((name.clone(), "the list is empty".into()));
            }
            let mut values = Vec::new();
            for v in list {
                let s = match (key, v) {
                    (Key::Bar, toml::Value::String(t)) => Setting::Text(t.clone()),
                    (Key::Bar, _) => {
                        return Err((name.clone(), format!("`{v}` is not a bar mode name")));
                    }
                    _ => Setting::Number(number(name, v)?),
                };
                if values.contains(&s) {
                    return Err((name.clone(), format!("{s} is listed twice")));
                }
                values.push(s);
            }
            keys.push((name.clone(), key, values));
        }
        if keys.is_empty() {
            return Err((String::new(), "[case.vary] varies nothing".into()));
        }
        Ok(Plan::Grid(keys))
    }

    /// How many variants the plan makes (`None`: more than `usize` holds).
    pub(super) fn count(&self) -> Option<usize> {
        match self {
            Plan::Grid(keys) => keys
                .iter()
                .try_fold(1usize, |n, (_, _, v)| n.checked_mul(v.len())),
            Plan::Samples { count, .. } => Some(*count),
        }
    }

    /// Whether `other` varies a case the same way (same keys, same values, same sample).
    pub(super) fn same_as(&self, other: &Plan) -> bool {
        format!("{self:?}") == format!("{other:?}")
    }

    /// The variants' values, in order, and each variant's name suffix.
    pub(super) fn variants(&self, case: &Case, dt: f64) -> Vec<(String, Vec<(Key, Setting)>)> {
        match self {
            Plan::Grid(keys) => {
                let n = self.count().unwrap_or(0);
                (0..n)
                    .map(|mut k| {
                        // The first key varies slowest (row-major).
                        let mut picks = vec![0; keys.len()];
                        for (j, (_, _, values)) in keys.iter().enumerate().rev() {
                            picks[j] = k % values.len();
                            k /= values.len();
                        }
                        let values: Vec<(Key, Setting)> = keys
                            .iter()
                            .zip(&picks)
                            .map(|((_, key, values), &p)| (*key, values[p].clone()))
                            .collect();
                        let suffix = keys
                            .iter()
                            .zip(&values)
                            .map(|((name, _, _), (_, s))| format!("{name}={s}"))
                            .collect::<Vec<_>>()
                            .join(",");
                        (format!("[{suffix}]"), values)
                    })
                    .collect()
            }
            Plan::Samples { count, seed, keys } => {
                let mut rng = ChaCha8Rng::seed_from_u64(*seed);
                (0..*count)
                    .map(|k| {
                        let values = keys
                            .iter()
                            .map(|(_, key, spread)| {
                                let x = match *spread {
                                    Spread::Uniform(a, b) => {
                                        let u: f64 = rand::distr::StandardUniform.sample(&mut rng);
                                        a + (b - a) * u
                                    }
                                    Spread::Normal(m, s) => {
                                        let z: f64 = rand_distr::StandardNormal.sample(&mut rng);
                                        m + s * z
                                    }
                                };
                                let x = match key.range(case, dt) {
                                    Some((lo, hi)) => x.clamp(lo, hi.max(lo)),
                                    None => x,
                                };
                                let x = if key.whole() { x.round() } else { round_sig(x) };
                                (*key, Setting::Number(x))
                            })
                            .collect();
                        (format!("#{k}"), values)
                    })
                    .collect()
            }
        }
    }

    /// The varied keys' names, in the order of a variant's values.
    pub(super) fn names(&self) -> Vec<String> {
        match self {
            Plan::Grid(keys) => keys.iter().map(|(n, _, _)| n.clone()).collect(),
            Plan::Samples { keys, .. } => keys.iter().map(|(n, _, _)| n.clone()).collect(),
        }
    }
}

/// `table`'s values by their dotted keys, a distribution (`{ uniform = .. }`, `{ normal = .. }`)
/// taken as a value.
fn flatten(prefix: &str, table: &toml::Table, out: &mut BTreeMap<String, toml::Value>) {
    for (k, v) in table {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(t) if !t.keys().any(|k| k == "uniform" || k == "normal") => {
                flatten(&key, t, out)
            }
            _ => {
                out.insert(key, v.clone());
            }
        }
    }
}

/// `x` to 6 significant digits: a sampled value prints short and reads back the same.
fn round_sig(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    format!("{x:.5e}").parse().unwrap_or(x)
}

/// Sets `key` to `value` on `case`; `rebuild` re-makes the case's scheduled fault `n` from its
/// spec (the suite's fault checks). Errors say why the value cannot be used.
pub(super) fn apply(
    case: &mut Case,
    key: Key,
    value: &Setting,
    dt: f64,
    rebuild: &dyn Fn(&mut Case, usize) -> Result<(), String>,
) -> Result<(), String> {
    let x = match value {
        Setting::Number(x) => *x,
        Setting::Text(_) => f64::NAN,
    };
    if let Some((lo, hi)) = key.range(case, dt)
        && !(lo..=hi).contains(&x)
    {
        return Err(format!("{value} is outside [{lo}, {hi}]"));
    }
    if key.whole() && x.fract() != 0.0 {
        return Err(format!("{value} is not a whole number"));
    }
    match key {
        Key::Speed => case.speed_kmh = x,
        Key::Bar => {
            case.bar = match value.to_string().as_str() {
                "none" => BarMode::None,
                "passive" => BarMode::Passive,
                "active" => BarMode::Active,
                other => return Err(format!("`{other}` is not one of none, passive, active")),
            }
        }
        Key::Seed => case.seed = x as u64,
        Key::RoadSeed => {
            let road = case.road.as_ref().ok_or("the case has no road")?;
            case.road =
                Some(crate::config::road_with_seed(road, x as u64).map_err(|e| e.to_string())?);
        }
        Key::FaultFrom(n) => {
            case.faults[n].0.from_s = x;
            rebuild(case, n)?;
        }
        Key::FaultValue(n) => {
            case.faults[n].0.value = Some(x);
            rebuild(case, n)?;
        }
        Key::Vehicle(p) => {
            case.vehicle.retain(|(q, _)| q.key != p.key);
            case.vehicle.push((p, x));
        }
    }
    Ok(())
}

/// One varied case's verdicts, summed up.
#[derive(Debug, Clone, Serialize)]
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
}

/// The worst variant of a varied case.
#[derive(Debug, Clone, Serialize)]
pub struct Worst {
    /// Its name.
    pub name: String,
    /// Its varied values.
    pub values: Vec<(String, Setting)>,
    /// Whether it passed.
    pub passed: bool,
    /// Its least-margin check, as `metric = measured, limit` (or why the run did not complete).
    pub check: String,
    /// That check's margin as a fraction of its bound: positive inside, negative outside (`None`
    /// for a check with no numeric bound, which counts as the worst when it fails).
    pub margin: Option<f64>,
}

/// A check's margin to its numeric bound, as a fraction of the bound (`None`: no numeric bound
/// or nothing measured).
pub fn margin(check: &super::Check) -> Option<f64> {
    let x = match &check.measured {
        Some(super::metrics::Value::Number(x)) if x.is_finite() => *x,
        _ => return None,
    };
    let rel = |d: f64, bound: f64| d / bound.abs().max(1e-9);
    let above = check.min.map(|m| rel(x - m, m));
    let below = check.max.map(|m| rel(m - x, m));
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
                });
                worst_score.push(f64::INFINITY);
                out.len() - 1
            }
        };
        let s = &mut out[k];
        s.variants += 1;
        s.passed += usize::from(c.passed);
        s.pass_rate = s.passed as f64 / s.variants as f64;
        let (score, check, m) = match &c.incomplete {
            Some(why) => (f64::NEG_INFINITY, format!("incomplete: {why}"), None),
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
                    (score, k.line(), m)
                })
                .min_by(|a, b| a.0.total_cmp(&b.0))
                .unwrap_or((f64::INFINITY, String::new(), None)),
        };
        if s.worst.is_none() || score < worst_score[k] {
            worst_score[k] = score;
            s.worst = Some(Worst {
                name: c.name.clone(),
                values: v.values.clone(),
                passed: c.passed,
                check,
                margin: m,
            });
        }
    }
    out
}
