//! Parsing, validating and sampling one steering rule.

use std::io::Read;
use std::path::Path;

/// Largest road-wheel angle a rule may ask for, deg (the plant's physical steering limit).
pub const MAX_ROAD_WHEEL_ANGLE_DEG: f64 = 40.0;

/// The rules that ship with rollplant, by name, with their CSV text.
pub const NAMED_RULES: [(&str, &str); 7] = [
    (
        "paper-fig5",
        include_str!("../../hil-config/maneuvers/paper-fig5.csv"),
    ),
    (
        "step-steer",
        include_str!("../../hil-config/maneuvers/step-steer.csv"),
    ),
    (
        "slowly-increasing-steer",
        include_str!("../../hil-config/maneuvers/slowly-increasing-steer.csv"),
    ),
    (
        "sine-with-dwell",
        include_str!("../../hil-config/maneuvers/sine-with-dwell.csv"),
    ),
    (
        "fishhook",
        include_str!("../../hil-config/maneuvers/fishhook.csv"),
    ),
    (
        "j-turn",
        include_str!("../../hil-config/maneuvers/j-turn.csv"),
    ),
    (
        "straight",
        include_str!("../../hil-config/maneuvers/straight.csv"),
    ),
];

/// A steering rule: breakpoints of road-wheel angle against time.
#[derive(Debug, Clone, PartialEq)]
pub struct SteeringRule {
    /// Name (the named rule's, or the file's).
    pub name: String,
    /// What the rule is and where it comes from.
    pub label: String,
    /// Suggested run length, s (default: 2 s past the last breakpoint).
    pub duration_s: f64,
    /// Suggested speed, km/h, where the rule's standard fixes one.
    pub speed_kmh: Option<f64>,
    /// Breakpoint times, s, strictly increasing.
    times: Vec<f64>,
    /// Road-wheel angle at each breakpoint, rad.
    angles: Vec<f64>,
}

/// A rule that could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ManeuverError {
    /// The file could not be read.
    #[error("cannot read steering rule {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// A line is malformed or out of range.
    #[error("{source_name}:{line}: {message}")]
    Line {
        /// The file or rule name.
        source_name: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// The file is larger than any steering rule (an endless device, a wrong file).
    #[error("steering rule {path} is larger than {max} bytes (a rule is a CSV of time and angle)")]
    TooLarge {
        /// The file.
        path: String,
        /// The largest rule read, bytes.
        max: u64,
    },
    /// Not a named rule and not a file.
    #[error("unknown manoeuvre `{0}`: not a named rule ({names}) and no such file", names = NAMED_RULES.map(|(n, _)| n).join(", "))]
    Unknown(String),
}

/// The largest steering rule file read, bytes: a 1 kHz table of 1,000 s is about 20 MB.
pub const MAX_RULE_BYTES: u64 = 64 << 20;

/// The named rule `name`, if there is one.
pub fn named(name: &str) -> Option<SteeringRule> {
    NAMED_RULES
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(n, text)| SteeringRule::parse(n, text).expect("shipped rules parse"))
}

impl SteeringRule {
    /// A named rule, or else a CSV file at that path.
    pub fn load(name_or_path: &str) -> Result<Self, ManeuverError> {
        if let Some(rule) = named(name_or_path) {
            return Ok(rule);
        }
        let path = Path::new(name_or_path);
        if !path.exists() {
            return Err(ManeuverError::Unknown(name_or_path.to_string()));
        }
        let io = |source| ManeuverError::Io {
            path: name_or_path.to_string(),
            source,
        };
        let mut text = String::new();
        std::fs::File::open(path)
            .map_err(io)?
            .take(MAX_RULE_BYTES + 1)
            .read_to_string(&mut text)
            .map_err(io)?;
        if text.len() as u64 > MAX_RULE_BYTES {
            return Err(ManeuverError::TooLarge {
                path: name_or_path.to_string(),
                max: MAX_RULE_BYTES,
            });
        }
        Self::parse(name_or_path, &text)
    }

    /// Parses a rule's CSV text; `source_name` names it in errors.
    pub fn parse(source_name: &str, text: &str) -> Result<Self, ManeuverError> {
        let err = |line: usize, message: String| ManeuverError::Line {
            source_name: source_name.to_string(),
            line,
            message,
        };
        let (mut label, mut duration, mut speed) = (String::new(), None, None);
        let (mut times, mut angles) = (Vec::new(), Vec::new());
        let mut header_seen = false;
        for (index, raw) in text.lines().enumerate() {
            let n = index + 1;
            let line = raw.trim();
            if line.is_empty() {
                continue;
            }
            if let Some(comment) = line.strip_prefix('#') {
                if let Some((key, value)) = comment.split_once(':') {
                    let value = value.trim();
                    let number = || {
                        value
                            .parse::<f64>()
                            .ok()
                            .filter(|v| v.is_finite() && *v > 0.0)
                            .ok_or_else(|| {
                                err(
                                    n,
                                    format!(
                                        "`{}` must be a positive number, got `{value}`",
                                        key.trim()
                                    ),
                                )
                            })
                    };
                    match key.trim() {
                        "label" => label = value.to_string(),
                        "duration_s" => duration = Some(number()?),
                        "speed_kmh" => speed = Some(number()?),
                        _ => {}
                    }
                }
                continue;
            }
            if !header_seen {
                if line.replace(' ', "") != "time_s,road_wheel_angle_deg" {
                    return Err(err(
                        n,
                        format!("expected the header `time_s,road_wheel_angle_deg`, got `{line}`"),
                    ));
                }
                header_seen = true;
                continue;
            }
            let mut fields = line.split(',').map(str::trim);
            let (Some(t), Some(a), None) = (fields.next(), fields.next(), fields.next()) else {
                return Err(err(
                    n,
                    format!("expected two values `time_s,road_wheel_angle_deg`, got `{line}`"),
                ));
            };
            let parse = |what: &str, s: &str| {
                s.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| err(n, format!("{what} `{s}` is not a finite number")))
            };
            let (t, a) = (parse("time", t)?, parse("angle", a)?);
            if t < 0.0 {
                return Err(err(n, format!("time {t} s is negative")));
            }
            if let Some(&last) = times.last()
                && t <= last
            {
                return Err(err(
                    n,
                    format!("time {t} s does not increase (previous row {last} s)"),
                ));
            }
            if a.abs() > MAX_ROAD_WHEEL_ANGLE_DEG {
                return Err(err(
                    n,
                    format!(
                        "road-wheel angle {a} deg is outside [-{m}, {m}] deg",
                        m = MAX_ROAD_WHEEL_ANGLE_DEG
                    ),
                ));
            }
            times.push(t);
            angles.push(a.to_radians());
        }
        if times.is_empty() {
            return Err(err(
                text.lines().count().max(1),
                "no breakpoints (need the header and at least one row)".into(),
            ));
        }
        let last = *times.last().expect("non-empty");
        Ok(Self {
            name: source_name.to_string(),
            label,
            duration_s: duration.unwrap_or(last + 2.0),
            speed_kmh: speed,
            times,
            angles,
        })
    }

    /// Road-wheel angle at time `t` (s), rad: linear between breakpoints, held outside them.
    pub fn angle_at(&self, t: f64) -> f64 {
        let k = self.times.partition_point(|&tk| tk <= t);
        if k == 0 {
            return self.angles[0];
        }
        if k == self.times.len() {
            return self.angles[k - 1];
        }
        let (t0, t1) = (self.times[k - 1], self.times[k]);
        let (a0, a1) = (self.angles[k - 1], self.angles[k]);
        a0 + (a1 - a0) * (t - t0) / (t1 - t0)
    }

    /// The rule with every angle multiplied by `factor` (the manoeuvre's size: 0.5 steers half
    /// as far, -1 the other way), its timing and name unchanged.
    pub fn scaled(&self, factor: f64) -> Self {
        Self {
            label: format!("{}, scaled by {factor}", self.label),
            angles: self.angles.iter().map(|a| a * factor).collect(),
            ..self.clone()
        }
    }

    /// The largest road-wheel angle of the rule, in magnitude, rad.
    pub fn peak_angle(&self) -> f64 {
        self.angles.iter().fold(0.0, |m, a| m.max(a.abs()))
    }

    /// The breakpoints as (time s, angle rad).
    pub fn breakpoints(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.times.iter().copied().zip(self.angles.iter().copied())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scaled_rule_steers_in_proportion_at_the_same_times() {
        let r = SteeringRule::parse("t", "time_s,road_wheel_angle_deg\n0,0\n1,4\n2,-2\n").unwrap();
        let half = r.scaled(-0.5);
        assert_eq!(half.duration_s, r.duration_s);
        assert!((half.angle_at(1.5) + 0.5 * r.angle_at(1.5)).abs() < 1e-15);
        assert!((r.peak_angle() - 4f64.to_radians()).abs() < 1e-15);
        assert!((half.peak_angle() - 2f64.to_radians()).abs() < 1e-15);
    }

    #[test]
    fn interpolates_linearly_and_holds_after_the_last_row() {
        let r = SteeringRule::parse("t", "time_s,road_wheel_angle_deg\n0,0\n1,4\n2,2\n").unwrap();
        assert_eq!(r.angle_at(-1.0), 0.0);
        assert!((r.angle_at(0.5) - 2f64.to_radians()).abs() < 1e-15);
        assert!((r.angle_at(1.5) - 3f64.to_radians()).abs() < 1e-15);
        assert_eq!(r.angle_at(2.0), 2f64.to_radians());
        assert_eq!(r.angle_at(99.0), 2f64.to_radians());
        assert_eq!(r.duration_s, 4.0);
    }

    #[test]
    fn errors_name_the_line() {
        let cases = [
            ("time,angle\n0,0\n", 1, "header"),
            (
                "time_s,road_wheel_angle_deg\n0,0\n0,1\n",
                3,
                "does not increase",
            ),
            ("time_s,road_wheel_angle_deg\n0,90\n", 2, "outside"),
            ("time_s,road_wheel_angle_deg\n0,abc\n", 2, "not a finite"),
            ("time_s,road_wheel_angle_deg\n0,1,2\n", 2, "two values"),
            ("time_s,road_wheel_angle_deg\n", 1, "no breakpoints"),
        ];
        for (text, line, what) in cases {
            let e = SteeringRule::parse("f.csv", text).unwrap_err().to_string();
            assert!(
                e.starts_with(&format!("f.csv:{line}:")) && e.contains(what),
                "{e}"
            );
        }
    }

    #[test]
    fn every_named_rule_parses_with_a_label() {
        for (name, _) in NAMED_RULES {
            let r = named(name).unwrap();
            assert!(!r.label.is_empty(), "{name}");
        }
        assert!(matches!(
            SteeringRule::load("no-such-rule"),
            Err(ManeuverError::Unknown(_))
        ));
    }
}
