//! A road as its file describes it: sections along the path, each with a length and a
//! surface, built into a [`RoadTable`] once when the road is loaded.
//!
//! ```toml
//! description = "a left-wheel bump after 30 m"
//! sample_m = 0.01            # the table's sample step, m (default 0.02)
//!
//! [[section]]
//! surface = "flat"
//! length_m = 30.0
//!
//! [[section]]
//! surface = "bump"           # flat | iso8608 | bump | pothole | step | ramp | measured
//! length_m = 0.6
//! height_m = 0.05
//! side = "left"              # left | right | both (default)
//! ```
//!
//! Heights add up along the road: each section starts where the previous one ended on each
//! track (a step or a ramp lifts everything after it). Section lengths are rounded to whole
//! sample steps.

use super::iso8608::{self, Iso8608, Tracks};
use super::table::{MIN_MU, RoadTable, TableError};
use std::f64::consts::PI;

/// A road file: its sections in order along the path.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoadSpec {
    /// What the road is, for people.
    #[serde(default)]
    pub description: String,
    /// The table's sample step, m (default 0.02 m: ten samples over a 0.2 m tire contact
    /// patch, well inside ISO 8608's 2.83 cycle/m band).
    #[serde(default = "default_sample_m")]
    pub sample_m: f64,
    /// The sections, in order from the start.
    #[serde(rename = "section", default)]
    pub sections: Vec<Section>,
}

fn default_sample_m() -> f64 {
    0.02
}

/// One stretch of road. Which keys apply depends on `surface`; a key that does not apply is
/// refused rather than ignored.
#[derive(Debug, Clone, PartialEq, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Section {
    /// `flat`, `iso8608`, `bump`, `pothole`, `step`, `ramp` or `measured`.
    pub surface: String,
    /// Length along the path, m (a measured section: default the file's length).
    pub length_m: Option<f64>,
    /// `iso8608`: the ISO 8608 class, "A" to "H" (its Gd(n0) is the class mean).
    pub class: Option<String>,
    /// `iso8608`: the displacement PSD at n0 = 0.1 cycle/m, m^3, instead of a class.
    pub gd_n0: Option<f64>,
    /// `iso8608`: the PSD's slope w in Gd(n) = Gd(n0) (n/n0)^-w (default 2, ISO 8608's).
    pub waviness: Option<f64>,
    /// `iso8608`: the band of spatial frequencies generated, cycle/m (default [0.011, 2.83],
    /// ISO 8608's octave bands from 0.011 to 2.83).
    pub band: Option<[f64; 2]>,
    /// `iso8608`: the random seed (default 1); the same seed gives the same road everywhere.
    pub seed: Option<u64>,
    /// `iso8608`: `identical`, `independent` or `coherent` (default) left and right tracks.
    pub tracks: Option<String>,
    /// `iso8608` with coherent tracks: the distance between the two wheel tracks, m (default
    /// 1.5 m, a car's track width).
    pub track_width_m: Option<f64>,
    /// `iso8608`: the length over which the profile fades in and out at the section's ends,
    /// m (default 5 m, at most half the section), so that it joins its neighbours smoothly.
    pub fade_m: Option<f64>,
    /// `bump`, `step`, `ramp`: the rise, m (negative for a dip or a step down).
    pub height_m: Option<f64>,
    /// `pothole`: how deep, m (positive).
    pub depth_m: Option<f64>,
    /// `pothole`, `step`: the length of each cosine edge, m (default 0.02 m).
    pub edge_m: Option<f64>,
    /// `bump`, `pothole`, `step`, `ramp`: `left`, `right` or `both` (default).
    pub side: Option<String>,
    /// `measured`: the CSV file (`s_m, z_left_m, z_right_m[, mu_left, mu_right]`), relative to
    /// the road file.
    pub file: Option<String>,
    /// Friction of both tracks as a fraction of the tire data's own surface (default 1: wet
    /// asphalt is about 0.7, snow 0.3, ice 0.1).
    pub mu: Option<f64>,
    /// Friction of the left track (split-mu), overrides `mu`.
    pub mu_left: Option<f64>,
    /// Friction of the right track, overrides `mu`.
    pub mu_right: Option<f64>,
}

/// A road that cannot be built: which section, which key, why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RoadError {
    /// A section's key is missing, out of range or does not apply.
    #[error("section {section} ({surface}): `{key}` {reason}")]
    Key {
        /// 1-based index of the section.
        section: usize,
        /// Its surface.
        surface: String,
        /// The key.
        key: &'static str,
        /// Why.
        reason: String,
    },
    /// The road as a whole is not usable.
    #[error("{0}")]
    Road(String),
    /// The table refused the samples.
    #[error(transparent)]
    Table(#[from] TableError),
}

/// A measured road: distances along it (m, increasing), the two tracks' heights (m) and
/// optionally their friction.
#[derive(Debug, Clone, PartialEq)]
pub struct Measured {
    /// Distance of each row, m, strictly increasing.
    pub s_m: Vec<f64>,
    /// Left and right heights, m.
    pub height: [Vec<f64>; 2],
    /// Left and right friction fractions, when the file has them.
    pub mu: Option<[Vec<f64>; 2]>,
}

impl Measured {
    /// Reads a CSV road: a header line naming `s_m, z_left_m, z_right_m[, mu_left, mu_right]`,
    /// then one row per point, `s_m` strictly increasing. Lines starting with `#` are comments.
    pub fn parse_csv(text: &str) -> Result<Self, String> {
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
        let (_, header) = lines.next().ok_or("the file is empty")?;
        let names: Vec<&str> = header.split(',').map(str::trim).collect();
        let with_mu = match names.as_slice() {
            ["s_m", "z_left_m", "z_right_m"] => false,
            ["s_m", "z_left_m", "z_right_m", "mu_left", "mu_right"] => true,
            _ => {
                return Err(format!(
                    "the header is `{header}`, not `s_m,z_left_m,z_right_m[,mu_left,mu_right]`"
                ));
            }
        };
        let mut m = Measured {
            s_m: Vec::new(),
            height: [Vec::new(), Vec::new()],
            mu: with_mu.then(|| [Vec::new(), Vec::new()]),
        };
        for (index, line) in lines {
            let row: Result<Vec<f64>, _> = line.split(',').map(|f| f.trim().parse()).collect();
            let row = match row {
                Ok(r) if r.len() == names.len() && r.iter().all(|v| v.is_finite()) => r,
                _ => {
                    return Err(format!(
                        "line {}: `{line}` is not {} finite numbers",
                        index + 1,
                        names.len()
                    ));
                }
            };
            if m.s_m.last().is_some_and(|&last| row[0] <= last) {
                return Err(format!(
                    "line {}: s_m = {} does not increase",
                    index + 1,
                    row[0]
                ));
            }
            m.s_m.push(row[0]);
            m.height[0].push(row[1]);
            m.height[1].push(row[2]);
            if let Some(mu) = &mut m.mu {
                mu[0].push(row[3]);
                mu[1].push(row[4]);
            }
        }
        if m.s_m.len() < 2 {
            return Err("a measured road needs at least two rows".into());
        }
        Ok(m)
    }

    /// The measured length, m.
    pub fn length_m(&self) -> f64 {
        self.s_m[self.s_m.len() - 1] - self.s_m[0]
    }

    /// Heights and friction at `u` m from the first row, linear between rows.
    fn at(&self, u: f64) -> [f64; 4] {
        let s = self.s_m[0] + u;
        let i = self
            .s_m
            .partition_point(|&x| x <= s)
            .clamp(1, self.s_m.len() - 1);
        let (s0, s1) = (self.s_m[i - 1], self.s_m[i]);
        let t = ((s - s0) / (s1 - s0)).clamp(0.0, 1.0);
        let lerp = |v: &[f64]| v[i - 1] + t * (v[i] - v[i - 1]);
        let (ml, mr) = self
            .mu
            .as_ref()
            .map_or((1.0, 1.0), |m| (lerp(&m[0]), lerp(&m[1])));
        [lerp(&self.height[0]), lerp(&self.height[1]), ml, mr]
    }
}

/// The keys each surface takes besides `surface`, `length_m` and the friction keys.
const KEYS: &[(&str, &[&str])] = &[
    ("flat", &[]),
    (
        "iso8608",
        &[
            "class",
            "gd_n0",
            "waviness",
            "band",
            "seed",
            "tracks",
            "track_width_m",
            "fade_m",
        ],
    ),
    ("bump", &["height_m", "side"]),
    ("pothole", &["depth_m", "edge_m", "side"]),
    ("step", &["height_m", "edge_m", "side"]),
    ("ramp", &["height_m", "side"]),
    ("measured", &["file"]),
];

impl RoadSpec {
    /// Parses a road file's TOML text (the keys are checked by [`RoadSpec::build`]).
    pub fn parse(text: &str) -> Result<Self, toml::de::Error> {
        toml::from_str(text)
    }

    /// The names of the measured files the sections read, in order.
    pub fn measured_files(&self) -> Vec<&str> {
        self.sections
            .iter()
            .filter_map(|s| s.file.as_deref())
            .collect()
    }

    /// Builds the table. `measured` gives the data of each `measured` section's file (the
    /// loader reads them; this room does no I/O).
    pub fn build(
        &self,
        measured: &dyn Fn(&str) -> Result<Measured, String>,
    ) -> Result<RoadTable, RoadError> {
        Ok(self.build_sections(measured)?.0)
    }

    /// [`RoadSpec::build`], and each section as built ([`Built`]).
    pub fn build_sections(
        &self,
        measured: &dyn Fn(&str) -> Result<Measured, String>,
    ) -> Result<(RoadTable, Vec<Built>), RoadError> {
        let step = self.sample_m;
        if !(step.is_finite() && (1e-3..=0.1).contains(&step)) {
            return Err(RoadError::Road(format!(
                "`sample_m` = {step} is outside the allowed range [0.001, 0.1] m"
            )));
        }
        if self.sections.is_empty() {
            return Err(RoadError::Road(
                "a road needs at least one [[section]]".into(),
            ));
        }
        let mut height: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
        let mut mu: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
        let mut base = [0.0; 2];
        let mut last_mu = [1.0; 2];
        let mut built = Vec::with_capacity(self.sections.len());
        for (index, section) in self.sections.iter().enumerate() {
            let mut shape = Shape::of(index + 1, section, step, measured)?;
            let n = ((shape.length_m / step).round() as usize).max(1);
            shape.length_m = n as f64 * step;
            let start = height[0].len() as f64 * step;
            built.push(Built {
                span_m: (start, start + shape.length_m),
                iso8608: shape.iso8608.take(),
            });
            for j in 0..n {
                let v = shape.at(j as f64 * step);
                for side in 0..2 {
                    height[side].push(base[side] + v[side]);
                    mu[side].push(v[2 + side]);
                }
            }
            let end = shape.at(shape.length_m);
            base = [base[0] + end[0], base[1] + end[1]];
            last_mu = [end[2], end[3]];
        }
        for side in 0..2 {
            height[side].push(base[side]);
            mu[side].push(last_mu[side]);
        }
        Ok((RoadTable::new(step, height, mu)?, built))
    }
}

/// A section as built: where it lies, and what an ISO 8608 one was generated from.
#[derive(Debug, Clone, PartialEq)]
pub struct Built {
    /// Where it starts and ends along the path, m (its length rounded to whole sample steps).
    pub span_m: (f64, f64),
    /// An `iso8608` section's generator with every default filled in (class resolved to its
    /// Gd(n0)); `None` for the other surfaces.
    pub iso8608: Option<Iso8608>,
}

/// A section made ready to sample: its length and its heights as a function of the distance
/// into it.
struct Shape {
    length_m: f64,
    /// The generator of an `iso8608` section.
    iso8608: Option<Iso8608>,
    /// The section's friction per track (a measured file's own friction is multiplied in
    /// [`Shape::at`]).
    mu: [f64; 2],
    kind: Kind,
}

enum Kind {
    Flat,
    /// Generated heights every sample step (left, right), the fade length, m, and the step.
    Profile([Vec<f64>; 2], f64, f64),
    /// Rise per track (left, right), m, and the edge length, m.
    Bump([f64; 2]),
    Pothole([f64; 2], f64),
    Step([f64; 2], f64),
    Ramp([f64; 2]),
    Measured(Measured),
}

impl Shape {
    fn of(
        section_no: usize,
        s: &Section,
        step: f64,
        measured: &dyn Fn(&str) -> Result<Measured, String>,
    ) -> Result<Self, RoadError> {
        let err = |key: &'static str, reason: String| RoadError::Key {
            section: section_no,
            surface: s.surface.clone(),
            key,
            reason,
        };
        let Some((_, allowed)) = KEYS.iter().find(|(name, _)| *name == s.surface) else {
            let names: Vec<&str> = KEYS.iter().map(|(n, _)| *n).collect();
            return Err(err(
                "surface",
                format!("must be one of {}", names.join(", ")),
            ));
        };
        for (key, given) in [
            ("class", s.class.is_some()),
            ("gd_n0", s.gd_n0.is_some()),
            ("waviness", s.waviness.is_some()),
            ("band", s.band.is_some()),
            ("seed", s.seed.is_some()),
            ("tracks", s.tracks.is_some()),
            ("track_width_m", s.track_width_m.is_some()),
            ("fade_m", s.fade_m.is_some()),
            ("height_m", s.height_m.is_some()),
            ("depth_m", s.depth_m.is_some()),
            ("edge_m", s.edge_m.is_some()),
            ("side", s.side.is_some()),
            ("file", s.file.is_some()),
        ] {
            if given && !allowed.contains(&key) {
                return Err(err(
                    key,
                    format!("does not apply to a {} section", s.surface),
                ));
            }
        }
        let ranged =
            |key: &'static str, v: Option<f64>, default: Option<f64>, lo: f64, hi: f64| match v
                .or(default)
            {
                Some(x) if x.is_finite() && (lo..=hi).contains(&x) => Ok(x),
                Some(x) => Err(err(
                    key,
                    format!("= {x} is outside the allowed range [{lo}, {hi}]"),
                )),
                None => Err(err(key, "is needed".into())),
            };
        let mu_both = ranged("mu", s.mu, Some(1.0), MIN_MU, 2.0)?;
        let mu = [
            ranged("mu_left", s.mu_left, Some(mu_both), MIN_MU, 2.0)?,
            ranged("mu_right", s.mu_right, Some(mu_both), MIN_MU, 2.0)?,
        ];
        let sides = |rise: f64| -> Result<[f64; 2], RoadError> {
            match s.side.as_deref().unwrap_or("both") {
                "both" => Ok([rise, rise]),
                "left" => Ok([rise, 0.0]),
                "right" => Ok([0.0, rise]),
                other => Err(err(
                    "side",
                    format!("= \"{other}\" is not left, right or both"),
                )),
            }
        };
        let data = match s.surface.as_str() {
            "measured" => {
                let file = s
                    .file
                    .as_deref()
                    .ok_or_else(|| err("file", "is needed".into()))?;
                Some(
                    measured(file)
                        .map_err(|reason| err("file", format!("\"{file}\": {reason}")))?,
                )
            }
            _ => None,
        };
        let default_length = data.as_ref().map(Measured::length_m);
        let length_m = ranged("length_m", s.length_m, default_length, step, 1e6)?;
        let edge = |max: f64| ranged("edge_m", s.edge_m, Some(0.02_f64.min(max)), step, max);
        let mut iso = None;
        let kind = match s.surface.as_str() {
            "flat" => Kind::Flat,
            "bump" => Kind::Bump(sides(ranged("height_m", s.height_m, None, -0.5, 0.5)?)?),
            "pothole" => {
                let depth = ranged("depth_m", s.depth_m, None, 0.0, 0.5)?;
                Kind::Pothole(sides(-depth)?, edge(0.5 * length_m)?)
            }
            "step" => Kind::Step(
                sides(ranged("height_m", s.height_m, None, -0.5, 0.5)?)?,
                edge(length_m)?,
            ),
            "ramp" => Kind::Ramp(sides(ranged("height_m", s.height_m, None, -100.0, 100.0)?)?),
            "measured" => Kind::Measured(data.expect("read above")),
            _ => {
                let gd_n0 = match (&s.class, s.gd_n0) {
                    (Some(_), Some(_)) => {
                        return Err(err("gd_n0", "and `class` cannot both be given".into()));
                    }
                    (Some(c), None) => {
                        let mut chars = c.chars();
                        match (chars.next().and_then(iso8608::class_gd_n0), chars.next()) {
                            (Some(g), None) => g,
                            _ => return Err(err("class", format!("= \"{c}\" is not A to H"))),
                        }
                    }
                    (None, g) => ranged("gd_n0", g, None, 1e-9, 1e-2)?,
                };
                let band = s
                    .band
                    .unwrap_or([iso8608::DEFAULT_BAND.0, iso8608::DEFAULT_BAND.1]);
                let nyquist = 0.5 / step;
                if !(band[0] > 0.0 && band[0] < band[1] && band[1] <= nyquist) {
                    return Err(err(
                        "band",
                        format!(
                            "= [{}, {}] must be increasing, above 0 and at most the sample step's \
                             Nyquist frequency {nyquist} cycle/m",
                            band[0], band[1]
                        ),
                    ));
                }
                let tracks = match s.tracks.as_deref().unwrap_or("coherent") {
                    "identical" => Tracks::Identical,
                    "independent" => Tracks::Independent,
                    "coherent" => Tracks::Coherent {
                        track_width_m: ranged(
                            "track_width_m",
                            s.track_width_m,
                            Some(1.5),
                            0.5,
                            3.0,
                        )?,
                    },
                    other => {
                        return Err(err(
                            "tracks",
                            format!("= \"{other}\" is not identical, independent or coherent"),
                        ));
                    }
                };
                if s.track_width_m.is_some() && !matches!(tracks, Tracks::Coherent { .. }) {
                    return Err(err(
                        "track_width_m",
                        "applies to coherent tracks only".into(),
                    ));
                }
                let spec = Iso8608 {
                    gd_n0,
                    waviness: ranged(
                        "waviness",
                        s.waviness,
                        Some(iso8608::DEFAULT_WAVINESS),
                        1.0,
                        4.0,
                    )?,
                    band: (band[0], band[1]),
                    seed: s.seed.unwrap_or(1),
                    tracks,
                };
                let fade = ranged(
                    "fade_m",
                    s.fade_m,
                    Some(5.0_f64.min(0.5 * length_m)),
                    0.0,
                    0.5 * length_m,
                )?;
                let tracks = iso8608::profile(&spec, length_m, step)
                    .map_err(|e| err("class", format!("cannot be generated: {e}")))?;
                iso = Some(spec);
                Kind::Profile(tracks, fade, step)
            }
        };
        Ok(Self {
            length_m,
            iso8608: iso,
            mu,
            kind,
        })
    }

    /// Left and right height (m, from the section's start level) and friction at `u` m into
    /// the section, `u` in [0, length].
    fn at(&self, u: f64) -> [f64; 4] {
        let len = self.length_m;
        let [ml, mr] = self.mu;
        let cos_edge = |x: f64, edge: f64| 0.5 * (1.0 - (PI * (x / edge).clamp(0.0, 1.0)).cos());
        let both = |rise: [f64; 2], f: f64| [rise[0] * f, rise[1] * f, ml, mr];
        match &self.kind {
            Kind::Flat => [0.0, 0.0, ml, mr],
            Kind::Bump(rise) => both(*rise, 0.5 * (1.0 - (2.0 * PI * u / len).cos())),
            Kind::Pothole(rise, edge) => both(*rise, cos_edge(u, *edge) * cos_edge(len - u, *edge)),
            Kind::Step(rise, edge) => both(*rise, cos_edge(u, *edge)),
            Kind::Ramp(rise) => both(*rise, u / len),
            Kind::Profile(tracks, fade, step) => {
                let taper = if *fade > 0.0 {
                    cos_edge(u, *fade) * cos_edge(len - u, *fade)
                } else {
                    1.0
                };
                let i = ((u / step).round() as usize).min(tracks[0].len() - 1);
                [tracks[0][i] * taper, tracks[1][i] * taper, ml, mr]
            }
            Kind::Measured(m) => {
                let v = m.at(u);
                let z0 = [m.height[0][0], m.height[1][0]];
                [v[0] - z0[0], v[1] - z0[1], v[2] * ml, v[3] * mr]
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn build(text: &str) -> Result<(RoadTable, Vec<Built>), RoadError> {
        RoadSpec::parse(text)
            .unwrap()
            .build_sections(&|_| Err("no files here".into()))
    }

    #[test]
    fn sections_add_up_along_the_road_and_each_shape_has_its_height() {
        let (t, spans) = build(
            "sample_m = 0.01\n\
             [[section]]\nsurface = \"flat\"\nlength_m = 1.0\n\
             [[section]]\nsurface = \"bump\"\nlength_m = 0.5\nheight_m = 0.04\nside = \"left\"\n\
             [[section]]\nsurface = \"step\"\nlength_m = 1.0\nheight_m = 0.1\nedge_m = 0.1\n\
             [[section]]\nsurface = \"pothole\"\nlength_m = 1.0\ndepth_m = 0.03\nside = \"right\"\n\
             [[section]]\nsurface = \"ramp\"\nlength_m = 2.0\nheight_m = -0.2\nmu_right = 0.4\n",
        )
        .unwrap();
        assert_eq!(spans.len(), 5);
        assert!((spans[4].span_m.1 - 5.5).abs() < 1e-9 && (t.length_m() - 5.5).abs() < 1e-9);
        assert!(spans.iter().all(|b| b.iso8608.is_none()));
        let at = |s: f64| t.at(s);
        // The bump's top, on the left track only.
        assert!((at(1.25)[0] - 0.04).abs() < 1e-12 && at(1.25)[1] == 0.0);
        // After the step both tracks stay 0.1 m up; the pothole dips the right one only.
        assert!((at(2.4)[0] - 0.1).abs() < 1e-12 && (at(2.4)[1] - 0.1).abs() < 1e-12);
        assert!((at(3.0)[1] - 0.07).abs() < 1e-12 && (at(3.0)[0] - 0.1).abs() < 1e-12);
        // The ramp goes down 0.2 m over its 2 m and the road stays there; mu on the right.
        assert!((at(4.5)[0] - 0.0).abs() < 1e-12, "{:?}", at(4.5));
        assert!((at(100.0)[0] + 0.1).abs() < 1e-12);
        assert_eq!((at(4.5)[2], at(4.5)[3]), (1.0, 0.4));
        assert_eq!(at(0.5)[3], 1.0);
    }

    #[test]
    fn a_key_that_does_not_apply_or_is_out_of_range_is_refused_by_name() {
        let err = |text: &str| build(text).unwrap_err().to_string();
        let e = err("[[section]]\nsurface = \"flat\"\nlength_m = 1.0\nheight_m = 0.1\n");
        assert_eq!(
            e,
            "section 1 (flat): `height_m` does not apply to a flat section"
        );
        let e = err("[[section]]\nsurface = \"bump\"\nlength_m = 1.0\n");
        assert_eq!(e, "section 1 (bump): `height_m` is needed");
        let e = err("[[section]]\nsurface = \"iso8608\"\nclass = \"Q\"\nlength_m = 100.0\n");
        assert!(e.contains("`class` = \"Q\" is not A to H"), "{e}");
        let e = err("[[section]]\nsurface = \"gravel\"\nlength_m = 1.0\n");
        assert!(e.contains("`surface` must be one of flat, iso8608"), "{e}");
        let e = err("[[section]]\nsurface = \"flat\"\nlength_m = 1.0\nmu = 0.0\n");
        assert!(
            e.contains("`mu` = 0 is outside the allowed range [0.05, 2]"),
            "{e}"
        );
        assert!(
            err("sample_m = 1.0\n[[section]]\nsurface = \"flat\"\nlength_m = 1.0\n")
                .contains("`sample_m` = 1")
        );
        assert!(err("").contains("at least one [[section]]"));
        assert!(RoadSpec::parse("[[section]]\nsurfce = \"flat\"\n").is_err());
    }

    #[test]
    fn a_measured_csv_is_read_and_its_mistakes_named() {
        let m =
            Measured::parse_csv("# a hump\ns_m,z_left_m,z_right_m\n0,0,0\n1,0.05,0.04\n2,0,0\n")
                .unwrap();
        assert_eq!(m.length_m(), 2.0);
        assert_eq!(m.at(0.5), [0.025, 0.02, 1.0, 1.0]);
        let e = Measured::parse_csv("s_m,z_left_m,z_right_m\n0,0,0\n0,1,1\n").unwrap_err();
        assert_eq!(e, "line 3: s_m = 0 does not increase");
        let e = Measured::parse_csv("s,z\n0,0\n").unwrap_err();
        assert!(e.contains("the header is `s,z`"), "{e}");
        let e = Measured::parse_csv("s_m,z_left_m,z_right_m\n0,0,x\n").unwrap_err();
        assert!(e.contains("line 2: `0,0,x` is not 3 finite numbers"), "{e}");
    }

    #[test]
    fn an_iso_section_is_built_with_its_defaults_filled_in() {
        let (_, built) =
            build("[[section]]\nsurface = \"iso8608\"\nlength_m = 50.0\nclass = \"C\"\nseed = 3\n")
                .unwrap();
        let iso = built[0].iso8608.as_ref().expect("the generator");
        assert_eq!(iso.gd_n0, iso8608::class_gd_n0('C').unwrap());
        assert_eq!(iso.band, iso8608::DEFAULT_BAND);
        assert_eq!(iso.waviness, iso8608::DEFAULT_WAVINESS);
        assert_eq!(iso.seed, 3);
        assert!(matches!(iso.tracks, Tracks::Coherent { track_width_m } if track_width_m == 1.5));
    }
}
