//! Suite files: a campaign's cases, each a manoeuvre with faults to inject and expectations on
//! the run's metrics. TOML; every error names the file, the key and the reason.
//!
//! ```toml
//! name = "smoke"
//!
//! [[case]]
//! name = "fig5-75-active"
//! maneuver = "paper-fig5"      # a named rule or a CSV file time_s,road_wheel_angle_deg
//! speed_kmh = 75
//! bar = "active"               # none | passive | active
//! duration_s = 3.0
//! road = "../roads/iso-c.toml" # a road file (relative to the suite's folder); default flat
//!
//! [[case.fault]]               # injected by the plant, in model time
//! kind = "drop"                # see `FaultSpec`
//! message = "ROLL_STATE"
//! from_s = 1.0
//! to_s = 1.2
//!
//! [[case.expect]]
//! metric = "max_roll_deg"      # see `metrics::METRICS`
//! max = 6.0
//!
//! [[case.expect]]              # relative to another case of the suite
//! metric = "max_roll_deg"
//! below_case = "fig5-75-passive"
//! by_percent = 30
//!
//! [[case.expect]]              # over a window, against another case (recovery)
//! metric = "max_roll_diff_deg"
//! against = "fig5-75-active"
//! from_s = 1.7
//! to_s = 3.0
//! max = 0.5
//! ```

use std::collections::HashSet;
use std::path::Path;

use serde::Deserialize;

use super::metrics::{self, MetricKind};
use std::collections::BTreeMap;

use rand::SeedableRng;
use rand::distr::Distribution;
use rand_chacha::ChaCha8Rng;

use super::vary::{MAX_VARIANTS, Setting, Variant};
use crate::bus::BusProfile;
use crate::bus::quantity::Output;
use crate::maneuver::SteeringRule;
use crate::model::BarMode;
use crate::model::limits::{CASE_DURATION_S, ROAD_WHEEL_ANGLE_DEG, SPEED_KMH};
use crate::model::param_table::Parameter;
use crate::plant::inject::{Fault, FaultError, FaultKind, Scheduled, Target, TargetKind};

/// A suite that cannot be used: file, key, reason.
#[derive(Debug, thiserror::Error)]
#[error("{file}: `{key}`: {reason}")]
pub struct SuiteError {
    /// The file.
    pub file: String,
    /// The key, e.g. `case[2].expect[0].metric`.
    pub key: String,
    /// Why.
    pub reason: String,
}

/// A parsed and checked suite.
#[derive(Debug, Clone)]
pub struct Suite {
    /// The suite's name.
    pub name: String,
    /// The file it came from.
    pub file: String,
    /// Its cases, in file order.
    pub cases: Vec<Case>,
}

/// One case.
#[derive(Debug, Clone)]
pub struct Case {
    /// Name, unique in the suite.
    pub name: String,
    /// The steering rule.
    pub rule: SteeringRule,
    /// Speed, km/h.
    pub speed_kmh: f64,
    /// Bar mode.
    pub bar: BarMode,
    /// Model time of the run, s.
    pub duration_s: f64,
    /// The road (`None`: flat and dry).
    pub road: Option<crate::config::Road>,
    /// Noise seed.
    pub seed: u64,
    /// Faults, as written (for the report) and as scheduled.
    pub faults: Vec<(FaultSpec, Scheduled)>,
    /// Expectations.
    pub expect: Vec<Expect>,
    /// Vehicle-file numbers this case sets over the campaign's vehicle (a variant's), each in
    /// its file unit and inside its range.
    pub vehicle: Vec<(&'static Parameter, f64)>,
    /// The variant this case is, if it is one of a varied case's (`[case.vary]`).
    pub variant: Option<Variant>,
}

/// A fault as the suite writes it.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    /// `drop`, `freeze`, `freeze_counter` (the counter freezes too), `bias`, `scale`, `stuck`,
    /// `noise`, `latency`, `wrong_checksum`, `counter_frozen`, `counter_jump`,
    /// `torque_stuck`, `torque_limit`, `torque_reversed`, `torque_lag`, `bus_off`,
    /// `steering_lost`, `period_scale`, `checksum_value`, `checksum_freeze`,
    /// `checksum_random`, `checksum_offset` (see [`FaultKind`]).
    pub kind: String,
    /// The message (drop, freeze, freeze_counter, period_scale, wrong_checksum, counter_*,
    /// checksum_*): one the plant sends, or one of the profile's restbus.
    pub message: Option<String>,
    /// Output quantity (bias, scale, stuck, noise), e.g. `roll_angle_deg`.
    pub signal: Option<String>,
    /// The fault's value: bias, factor, stuck value, noise sigma (the signal's bus unit),
    /// latency (ms), counter jump, torque limit (N m), actuator time constant (s), period
    /// factor, checksum value or offset (0-255).
    pub value: Option<f64>,
    /// The checksum_* kinds: how many frames of the window are corrupted (1-255; default
    /// every frame of the window).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub count: Option<i64>,
    /// Start, s of model time.
    pub from_s: f64,
    /// End, s of model time.
    pub to_s: f64,
}

/// An expectation on a metric.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Expect {
    /// The metric's name.
    pub metric: String,
    /// Lower bound.
    pub min: Option<f64>,
    /// Upper bound.
    pub max: Option<f64>,
    /// Exact value of a text metric (e.g. `min_wheel_load_wheel = "RR"`).
    pub equals: Option<String>,
    /// Fault names that must be among `plant_faults`.
    pub includes: Option<Vec<String>>,
    /// Fault names that must not be among `plant_faults`.
    pub excludes: Option<Vec<String>>,
    /// At least `by_percent` below this case's value of the same metric.
    pub below_case: Option<String>,
    /// How far below, %.
    pub by_percent: Option<f64>,
    /// At most `by_percent` above this case's value of the same metric (0: not worse).
    pub not_above_case: Option<String>,
    /// The case a difference metric compares with.
    pub against: Option<String>,
    /// Window start, s (default the run's start).
    pub from_s: Option<f64>,
    /// Window end, s (default the run's end).
    pub to_s: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSuite {
    name: String,
    #[serde(rename = "case")]
    cases: Vec<RawCase>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCase {
    name: String,
    maneuver: String,
    speed_kmh: Option<f64>,
    bar: String,
    duration_s: Option<f64>,
    road: Option<String>,
    #[serde(default)]
    seed: u64,
    #[serde(default, rename = "fault")]
    faults: Vec<FaultSpec>,
    /// Missing is an error (a case that checks nothing would count as a pass); `expect = []`
    /// runs a case unchecked on purpose.
    expect: Option<Vec<Expect>>,
    /// Variants of the case (see [`super::vary`]).
    vary: Option<toml::Table>,
}

/// Reads and checks a suite file; rules named by a relative CSV path are read from the suite's
/// folder. `profile` resolves message and signal names, `dt` the fault windows' steps.
pub fn load_suite(path: &Path, profile: &BusProfile, dt: f64) -> Result<Suite, SuiteError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| SuiteError {
        file: file.clone(),
        key: "-".into(),
        reason: format!("cannot read: {e}"),
    })?;
    parse_suite(&text, &file, path.parent(), profile, dt)
}

/// [`load_suite`] on text.
pub fn parse_suite(
    text: &str,
    file: &str,
    dir: Option<&Path>,
    profile: &BusProfile,
    dt: f64,
) -> Result<Suite, SuiteError> {
    let err = |key: String, reason: String| SuiteError {
        file: file.to_owned(),
        key,
        reason,
    };
    let raw: RawSuite = toml::from_str(text).map_err(|e| {
        let key = e
            .span()
            .map(|s| {
                // The line, and the case it is in (a missing field points at its table).
                let before = &text[..s.start.min(text.len())];
                let line = before.matches('\n').count() + 1;
                let end = text[before.len()..]
                    .find('\n')
                    .map_or(text.len(), |n| before.len() + n);
                let cases = text[..end]
                    .lines()
                    .filter(|l| l.trim() == "[[case]]")
                    .count();
                match cases {
                    0 => format!("line {line}"),
                    n => format!("case[{}], line {line}", n - 1),
                }
            })
            .unwrap_or_else(|| "-".into());
        err(key, e.message().to_owned())
    })?;
    if raw.cases.is_empty() {
        return Err(err("case".into(), "the suite has no case".into()));
    }
    let mut names = HashSet::new();
    for (i, c) in raw.cases.iter().enumerate() {
        if !names.insert(c.name.clone()) {
            return Err(err(
                format!("case[{i}].name"),
                format!("`{}` is the name of an earlier case", c.name),
            ));
        }
    }
    let mut cases: Vec<(Case, Option<Plan>)> = Vec::new();
    for (i, c) in raw.cases.into_iter().enumerate() {
        let at = |k: &str| format!("case[{i}].{k}");
        let rule = load_rule(&c.maneuver, dir).map_err(|e| err(at("maneuver"), e))?;
        let speed_kmh = c.speed_kmh.or(rule.speed_kmh).unwrap_or(60.0);
        SPEED_KMH
            .check(speed_kmh)
            .map_err(|e| err(at("speed_kmh"), e.to_string()))?;
        let bar = match c.bar.as_str() {
            "none" => BarMode::None,
            "passive" => BarMode::Passive,
            "active" => BarMode::Active,
            other => {
                return Err(err(
                    at("bar"),
                    format!("`{other}` is not one of none, passive, active"),
                ));
            }
        };
        let road = match &c.road {
            None => None,
            Some(file) => {
                let path = dir
                    .map(|d| d.join(file))
                    .filter(|p| p.exists())
                    .map_or_else(|| file.clone(), |p| p.display().to_string());
                Some(crate::config::load_road(&path).map_err(|e| err(at("road"), e.to_string()))?)
            }
        };
        let duration_s = c.duration_s.unwrap_or(rule.duration_s);
        CASE_DURATION_S
            .check(duration_s)
            .map_err(|e| err(at("duration_s"), e.to_string()))?;
        let mut faults = Vec::new();
        for (j, f) in c.faults.into_iter().enumerate() {
            let key = |k: &str| format!("case[{i}].fault[{j}].{k}");
            let scheduled =
                schedule(&f, duration_s, profile, dt).map_err(|(k, r)| err(key(k), r))?;
            faults.push((f, scheduled));
        }
        let Some(expect) = c.expect else {
            return Err(err(
                format!("case[{i}]"),
                "has no [[case.expect]]: a case that checks nothing would pass whatever \
                 happened (write `expect = []` to run it unchecked)"
                    .to_owned(),
            ));
        };
        for (j, e) in expect.iter().enumerate() {
            check_expect(e, &names, duration_s)
                .map_err(|(k, r)| err(format!("case[{i}].expect[{j}].{k}"), r))?;
        }
        let case = Case {
            name: c.name,
            rule,
            speed_kmh,
            bar,
            duration_s,
            road,
            seed: c.seed,
            faults,
            expect,
            vehicle: Vec::new(),
            variant: None,
        };
        let plan = match &c.vary {
            None => None,
            Some(table) => Some(Plan::parse(table, &case, dt).map_err(|(k, r)| {
                err(
                    if k.is_empty() {
                        at("vary")
                    } else {
                        format!("case[{i}].vary.{k}")
                    },
                    r,
                )
            })?),
        };
        cases.push((case, plan));
    }
    let mut total = 0usize;
    for (i, (_, plan)) in cases.iter().enumerate() {
        let n = plan.as_ref().map_or(Some(1), Plan::count);
        total = n.and_then(|n| total.checked_add(n)).unwrap_or(usize::MAX);
        if total > MAX_VARIANTS {
            return Err(err(
                format!("case[{i}].vary"),
                format!(
                    "the suite expands to more than {MAX_VARIANTS} cases: vary fewer keys or \
                     values, or split the suite"
                ),
            ));
        }
    }
    let cases = expand(cases, profile, dt).map_err(|(k, r)| err(k, r))?;
    let mut names = HashSet::new();
    for c in &cases {
        if !names.insert(c.name.as_str()) {
            return Err(err(
                "case".into(),
                format!("two cases are named `{}` once expanded: rename one", c.name),
            ));
        }
    }
    Ok(Suite {
        name: raw.name,
        file: file.to_owned(),
        cases,
    })
}

/// The window and the fault of `f` in a run of `duration_s`, scheduled in steps of `dt`.
fn schedule(
    f: &FaultSpec,
    duration_s: f64,
    profile: &BusProfile,
    dt: f64,
) -> Result<Scheduled, KeyError> {
    if !(0.0 <= f.from_s && f.from_s < f.to_s && f.to_s <= duration_s) {
        return Err((
            "from_s",
            format!(
                "the window [{}, {}] s is not inside the run [0, {duration_s}] s",
                f.from_s, f.to_s
            ),
        ));
    }
    let fault = fault_of(f, profile, dt)?;
    let step = |s: f64| (s / dt).round() as u64;
    Ok(Scheduled {
        fault,
        from_step: step(f.from_s),
        to_step: step(f.to_s),
    })
}

/// Each varied case replaced by its variants, in place; a variant's relative bounds name the
/// variant of the named case with the same values when that case is varied the same way.
fn expand(
    cases: Vec<(Case, Option<Plan>)>,
    profile: &BusProfile,
    dt: f64,
) -> Result<Vec<Case>, (String, String)> {
    let plans: std::collections::HashMap<String, Option<Plan>> = cases
        .iter()
        .map(|(c, p)| (c.name.clone(), p.clone()))
        .collect();
    let mut out = Vec::new();
    for (i, (case, plan)) in cases.into_iter().enumerate() {
        // A case measured against a varied case must be varied the same way.
        for (j, e) in case.expect.iter().enumerate() {
            for (key, other) in [
                ("below_case", &e.below_case),
                ("not_above_case", &e.not_above_case),
                ("against", &e.against),
            ] {
                let Some(other) = other else { continue };
                if let Some(Some(theirs)) = plans.get(other)
                    && !plan.as_ref().is_some_and(|p| p.same_as(theirs))
                {
                    return Err((
                        format!("case[{i}].expect[{j}].{key}"),
                        format!(
                            "`{other}` is varied and this case is not varied the same way: give \
                             it the same [case.vary], or name a case that is not varied"
                        ),
                    ));
                }
            }
        }
        let Some(plan) = plan else {
            out.push(case);
            continue;
        };
        let keys = plan.names();
        for (index, (suffix, values)) in plan.variants(&case, dt).into_iter().enumerate() {
            let mut v = case.clone();
            v.name = format!("{}{suffix}", case.name);
            let rebuild = |c: &mut Case, n: usize| {
                c.faults[n].1 = schedule(&c.faults[n].0, c.duration_s, profile, dt)
                    .map_err(|(k, r)| format!("fault {n} {k}: {r}"))?;
                Ok(())
            };
            for (name, (key, value)) in keys.iter().zip(&values) {
                apply(&mut v, *key, value, dt, &rebuild).map_err(|r| {
                    (
                        format!("case[{i}].vary.{name}"),
                        format!("variant {}: {r}", v.name),
                    )
                })?;
            }
            for e in &mut v.expect {
                for other in [&mut e.below_case, &mut e.not_above_case, &mut e.against]
                    .into_iter()
                    .flatten()
                {
                    if matches!(plans.get(other.as_str()), Some(Some(_))) {
                        *other = format!("{other}{suffix}");
                    }
                }
            }
            v.variant = Some(Variant {
                of: case.name.clone(),
                index,
                values: keys
                    .iter()
                    .cloned()
                    .zip(values.into_iter().map(|(_, s)| s))
                    .collect(),
            });
            out.push(v);
        }
    }
    Ok(out)
}

fn load_rule(maneuver: &str, dir: Option<&Path>) -> Result<SteeringRule, String> {
    let relative = dir.map(|d| d.join(maneuver));
    let path = match relative {
        Some(p) if maneuver.ends_with(".csv") && p.exists() => p.display().to_string(),
        _ => maneuver.to_owned(),
    };
    SteeringRule::load(&path).map_err(|e| e.to_string())
}

type KeyError = (&'static str, String);

fn fault_of(f: &FaultSpec, profile: &BusProfile, dt: f64) -> Result<Fault, KeyError> {
    let kind = FaultKind::from_name(&f.kind).ok_or_else(|| {
        let known: Vec<_> = FaultKind::ALL.iter().map(|k| k.name()).collect();
        (
            "kind",
            format!("`{}` is not a fault kind ({})", f.kind, known.join(", ")),
        )
    })?;
    let target = match kind.target() {
        TargetKind::Message | TargetKind::ProtectedMessage => match f.message.as_deref() {
            None => Target::Nothing,
            Some(name) => Target::Message(profile.sent_message_named(name).ok_or_else(|| {
                let known: Vec<_> = profile.outputs().iter().map(|m| m.name()).collect();
                let rest = match profile.restbus().messages.len() {
                    0 => "the profile has no restbus".to_owned(),
                    n => format!("its {n} messages are listed by `rollplant bus check`"),
                };
                (
                    "message",
                    format!(
                        "`{name}` is not a message the plant sends ({}), nor a restbus \
                         message of the profile ({rest})",
                        known.join(", ")
                    ),
                )
            })?),
        },
        TargetKind::Signal => match f.signal.as_deref() {
            None => Target::Nothing,
            Some(name) => Target::Signal(Output::from_name(name).ok_or((
                "signal",
                format!(
                    "`{name}` is not an output quantity (e.g. roll_angle_deg, wheel_load_fl_n)"
                ),
            ))?),
        },
        TargetKind::Nothing => Target::Nothing,
    };
    let count = match f.count {
        None => 0,
        Some(_) if !kind.takes_count() => {
            return Err((
                "count",
                format!(
                    "`{}` takes no count (only the checksum_* kinds do)",
                    kind.name()
                ),
            ));
        }
        Some(n) if (1..=255).contains(&n) => n as u8,
        Some(n) => {
            return Err((
                "count",
                format!("a frame count must be in [1, 255], not {n}"),
            ));
        }
    };
    kind.build(target, f.value.unwrap_or(f64::NAN), profile, dt)
        .and_then(|fault| fault.with_count(count))
        .map_err(|e| {
            let named = match (e, &f.message, &f.signal) {
                (FaultError::NotProtected, Some(m), _) => format!("`{m}`: {e}"),
                (FaultError::NotCarried, _, Some(q)) => format!("`{q}`: {e}"),
                _ => e.to_string(),
            };
            (e.key(), named)
        })
}

fn check_expect(e: &Expect, cases: &HashSet<String>, duration_s: f64) -> Result<(), KeyError> {
    let Some(kind) = metrics::kind_of(&e.metric) else {
        return Err((
            "metric",
            format!(
                "`{}` is not a metric ({})",
                e.metric,
                metrics::METRICS
                    .iter()
                    .map(|(n, _, _)| *n)
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ));
    };
    for (key, case) in [
        ("below_case", &e.below_case),
        ("not_above_case", &e.not_above_case),
        ("against", &e.against),
    ] {
        if let Some(c) = case
            && !cases.contains(c)
        {
            return Err((key, format!("`{c}` is not a case of this suite")));
        }
    }
    let bounds = [
        e.min.is_some() || e.max.is_some(),
        e.equals.is_some(),
        e.includes.is_some() || e.excludes.is_some(),
        e.below_case.is_some(),
        e.not_above_case.is_some(),
    ];
    if bounds.iter().filter(|b| **b).count() != 1 {
        return Err((
            "metric",
            "give exactly one kind of bound: min/max, equals, includes/excludes, below_case or \
             not_above_case"
                .into(),
        ));
    }
    if (e.below_case.is_some()) != e.by_percent.is_some() && e.not_above_case.is_none() {
        return Err(("by_percent", "below_case needs by_percent".into()));
    }
    match kind {
        MetricKind::Number => {
            if e.equals.is_some() || e.includes.is_some() || e.excludes.is_some() {
                return Err(("metric", format!("`{}` is a number", e.metric)));
            }
        }
        MetricKind::Text => {
            if e.equals.is_none() {
                return Err(("equals", format!("`{}` is text: use equals", e.metric)));
            }
        }
        MetricKind::Faults => {
            if e.includes.is_none() && e.excludes.is_none() {
                return Err((
                    "includes",
                    format!("`{}` is a set of faults: use includes/excludes", e.metric),
                ));
            }
            for name in e.includes.iter().chain(&e.excludes).flatten() {
                if !crate::bus::FaultBits::NAMED.iter().any(|(_, n)| n == name) {
                    return Err(("includes", format!("`{name}` is not a fault name")));
                }
            }
        }
        MetricKind::Difference => {
            if e.against.is_none() {
                return Err((
                    "against",
                    format!("`{}` compares with a case: give against", e.metric),
                ));
            }
        }
    }
    if kind != MetricKind::Difference && e.against.is_some() {
        return Err((
            "against",
            format!("`{}` does not compare with a case", e.metric),
        ));
    }
    let (from, to) = (e.from_s.unwrap_or(0.0), e.to_s.unwrap_or(duration_s));
    if !(0.0 <= from && from < to && to <= duration_s) {
        return Err((
            "from_s",
            format!("the window [{from}, {to}] s is not inside the run [0, {duration_s}] s"),
        ));
    }
    Ok(())
}

// `[case.vary]`: its keys, its plan and each variant's values set on a case (see
// [`super::vary`]).

/// What a key varies.
#[derive(Debug, Clone, Copy)]
enum Key {
    Speed,
    Bar,
    ManeuverScale,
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
            "maneuver.scale" => Key::ManeuverScale,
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
                        return Err(
                            "not a key that varies (speed_kmh, bar, maneuver.scale, seed, \
                             road.seed, fault.N.from_s, fault.N.value, vehicle.KEY)"
                                .into(),
                        );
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
            // As far as the steering command's range lets the rule's largest angle go.
            Key::ManeuverScale => {
                let peak = case.rule.peak_angle().to_degrees();
                let most = ROAD_WHEEL_ANGLE_DEG.max / peak;
                (peak > 0.0).then_some((-most, most))
            }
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
enum Spread {
    Uniform(f64, f64),
    Normal(f64, f64),
}

/// A case's `[case.vary]`, parsed.
#[derive(Debug, Clone)]
enum Plan {
    Grid(Vec<(String, Key, Vec<Setting>)>),
    Samples {
        count: usize,
        seed: u64,
        keys: Vec<(String, Key, Spread)>,
    },
}

/// A bad `[case.vary]`: the key under `vary` (empty for the table itself) and why.
type VaryError = (String, String);

impl Plan {
    /// Parses `table` for `case` (the case as written, before variation).
    fn parse(table: &toml::Table, case: &Case, dt: f64) -> Result<Plan, VaryError> {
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
    fn count(&self) -> Option<usize> {
        match self {
            Plan::Grid(keys) => keys
                .iter()
                .try_fold(1usize, |n, (_, _, v)| n.checked_mul(v.len())),
            Plan::Samples { count, .. } => Some(*count),
        }
    }

    /// Whether `other` varies a case the same way (same keys, same values, same sample).
    fn same_as(&self, other: &Plan) -> bool {
        format!("{self:?}") == format!("{other:?}")
    }

    /// The variants' values, in order, and each variant's name suffix.
    fn variants(&self, case: &Case, dt: f64) -> Vec<(String, Vec<(Key, Setting)>)> {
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
    fn names(&self) -> Vec<String> {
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
fn apply(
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
        Key::ManeuverScale => case.rule = case.rule.scaled(x),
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
