//! The sidecar of a candump log: the start settings `rollplant run --candump FILE` writes beside
//! its log as `FILE.replay.toml` ([`StartSettings`]), and what `rollplant replay` makes of them
//! with its own options (`StartOptions::choose`: the command line's, else the sidecar's, else
//! the defaults, with a warning where the two differ).

use std::path::{Path, PathBuf};

use anyhow::Context;
use serde::{Deserialize, Serialize};

use super::args::BusArgs;
use crate::model::BarMode;
use crate::model::limits::SPEED_KMH;
use crate::plant::Plant;

/// The options of `rollplant replay` that set up the plant as the run did; each left out is
/// the sidecar's, else its default.
#[derive(clap::Args)]
pub struct StartOptions {
    /// Plant settings file the run used (default: the sidecar's, else the shipped one).
    #[arg(long, value_name = "FILE")]
    pub config: Option<String>,
    /// Vehicle parameter file the run used (default: the sidecar's, else the shipped one).
    #[arg(long, value_name = "FILE")]
    pub vehicle: Option<String>,
    /// Road file the run used (default: the sidecar's, else flat and dry).
    #[arg(long, value_name = "FILE")]
    pub road: Option<String>,
    /// Start speed the run used, km/h (default: the sidecar's, else the plant settings').
    #[arg(long, value_name = "V", help = format!(
        "Start speed the run used, {} (default: the sidecar's, else the plant settings')",
        SPEED_KMH.text()
    ))]
    pub speed_kmh: Option<f64>,
    /// Bar mode the run started with (default: the sidecar's, else the plant settings').
    #[arg(long, value_parser = super::values::bar_mode())]
    pub bar: Option<BarMode>,
    /// The run took faults over the bus (`run --allow-fault-injection`): replay its
    /// FAULT_CTRL frames too (default: the sidecar's, else off).
    #[arg(long)]
    pub allow_fault_injection: bool,
    /// The bus profile the run used (default: the sidecar's, else the compiled-in one).
    #[command(flatten)]
    pub bus: BusArgs,
}

/// What the sidecar writes for a setting left at its compiled-in default.
const EMBEDDED_DEFAULT: &str = "embedded default";

/// The start settings of a run, as `rollplant run --candump FILE` writes them beside its log
/// ([`sidecar_path`]) and `rollplant replay` reads them: everything the replay must set up as
/// the run did. Paths are absolute where the run could resolve them; a setting the run left at
/// its compiled-in default reads `"embedded default"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StartSettings {
    /// The rollplant version that ran.
    pub rollplant_version: String,
    /// The bus profile file (`None`: the compiled-in profile).
    #[serde(with = "path_or_default")]
    pub bus_profile: Option<String>,
    /// The plant settings file (`None`: the compiled-in hil-config/plant.toml).
    #[serde(with = "path_or_default")]
    pub plant_config: Option<String>,
    /// The vehicle parameter file (`None`: the compiled-in paper vehicle).
    #[serde(with = "path_or_default")]
    pub vehicle: Option<String>,
    /// The road file (`None`: flat and dry; a sidecar written before roads has none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub road: Option<String>,
    /// The start speed, km/h: `--speed-kmh`, else the plant settings' (to 1e-9 km/h).
    pub speed_kmh: f64,
    /// The bar mode at start.
    pub bar: BarMode,
    /// Whether the run took FAULT_CTRL frames (`--allow-fault-injection`).
    pub allow_fault_injection: bool,
    /// The plant's step, s.
    pub dt_s: f64,
}

/// A path, or [`EMBEDDED_DEFAULT`] for none.
mod path_or_default {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(path: &Option<String>, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(path.as_deref().unwrap_or(super::EMBEDDED_DEFAULT))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<String>, D::Error> {
        let text = String::deserialize(d)?;
        Ok((text != super::EMBEDDED_DEFAULT).then_some(text))
    }
}

/// The sidecar of the candump log at `log`: `FILE.replay.toml` beside it.
pub fn sidecar_path(log: &Path) -> PathBuf {
    let mut name = log.as_os_str().to_owned();
    name.push(".replay.toml");
    PathBuf::from(name)
}

/// A speed in m/s as km/h, to 1e-9 km/h (60 km/h, not 60.00000000000001).
pub(super) fn kmh(mps: f64) -> f64 {
    (mps * 3.6 * 1e9).round() / 1e9
}

/// `path` made absolute (resolving links) where it exists, else as given.
fn absolute(path: &str) -> String {
    std::fs::canonicalize(path).map_or_else(|_| path.to_owned(), |p| p.display().to_string())
}

impl StartSettings {
    /// The settings `plant` was built with from these files (`None`: compiled in) and
    /// `--speed-kmh` (`None`: the plant settings'), with fault injection as given.
    pub fn of(
        plant: &Plant,
        bus_profile: Option<&Path>,
        plant_config: Option<&str>,
        vehicle: Option<&str>,
        road: Option<&str>,
        speed_kmh: Option<f64>,
        allow_fault_injection: bool,
    ) -> Self {
        let settings = plant.settings();
        Self {
            rollplant_version: env!("CARGO_PKG_VERSION").to_owned(),
            bus_profile: bus_profile.map(|p| absolute(&p.display().to_string())),
            plant_config: plant_config.map(absolute),
            vehicle: vehicle.map(absolute),
            road: road.map(absolute),
            speed_kmh: speed_kmh.unwrap_or_else(|| kmh(settings.speed)),
            bar: settings.bar_mode,
            allow_fault_injection,
            dt_s: settings.dt,
        }
    }

    /// Writes the sidecar of the log at `log`.
    pub fn write_beside(&self, log: &Path) -> anyhow::Result<()> {
        let path = sidecar_path(log);
        let text = format!(
            "# The start settings of the run that wrote {}: `rollplant replay --log` reads\n\
             # them. \"{EMBEDDED_DEFAULT}\" is the setting compiled into rollplant.\n{}",
            log.file_name().unwrap_or(log.as_os_str()).display(),
            toml::to_string(self).context("cannot write the start settings as TOML")?
        );
        std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))
    }

    /// Reads the sidecar of the log at `log`; `None` when there is none.
    pub fn read_beside(log: &Path) -> anyhow::Result<Option<Self>> {
        let path = sidecar_path(log);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
        };
        toml::from_str(&text)
            .map(Some)
            .with_context(|| format!("{}: not the start settings of a run", path.display()))
    }
}

/// The settings the replay uses, and where each came from.
pub(super) struct Chosen {
    pub bus: Option<PathBuf>,
    pub config: Option<String>,
    pub vehicle: Option<String>,
    pub road: Option<String>,
    pub speed_kmh: Option<f64>,
    pub bar: Option<BarMode>,
    pub allow_fault_injection: bool,
    /// The options neither the command line nor a sidecar gave (left at their defaults).
    pub defaulted: Vec<&'static str>,
    /// The settings given on the command line that differ from the sidecar's, one line each.
    pub warnings: Vec<String>,
}

/// A file setting: the command line's, else the sidecar's; a warning when both are given and
/// name different files.
fn choose_file(
    option: &str,
    given: Option<String>,
    recorded: Option<Option<String>>,
    sidecar: &Path,
    warnings: &mut Vec<String>,
) -> Option<String> {
    let show = |p: &Option<String>| p.clone().unwrap_or_else(|| EMBEDDED_DEFAULT.into());
    match (given, recorded) {
        (Some(g), Some(r)) => {
            if Some(absolute(&g)) != r {
                warnings.push(format!(
                    "{option} {g} given, the run used {} ({}): replaying with {g}",
                    show(&r),
                    sidecar.display()
                ));
            }
            Some(g)
        }
        (Some(g), None) => Some(g),
        (None, Some(r)) => r,
        (None, None) => None,
    }
}

impl StartOptions {
    /// The settings from these options and the sidecar at `sidecar` (`recorded`, what it holds).
    pub(super) fn choose(&self, recorded: Option<&StartSettings>, sidecar: &Path) -> Chosen {
        let a = self;
        let (mut defaulted, mut warnings) = (Vec::new(), Vec::new());
        let mut note = |given: bool, option: &'static str| {
            if !given && recorded.is_none() {
                defaulted.push(option);
            }
        };
        note(a.bus.profile.is_some(), "--bus");
        note(a.config.is_some(), "--config");
        note(a.vehicle.is_some(), "--vehicle");
        note(a.speed_kmh.is_some(), "--speed-kmh");
        note(a.bar.is_some(), "--bar");
        note(a.allow_fault_injection, "--allow-fault-injection");
        let bus = choose_file(
            "--bus",
            a.bus.profile.as_ref().map(|p| p.display().to_string()),
            recorded.map(|r| r.bus_profile.clone()),
            sidecar,
            &mut warnings,
        )
        .map(PathBuf::from);
        let config = choose_file(
            "--config",
            a.config.clone(),
            recorded.map(|r| r.plant_config.clone()),
            sidecar,
            &mut warnings,
        );
        let vehicle = choose_file(
            "--vehicle",
            a.vehicle.clone(),
            recorded.map(|r| r.vehicle.clone()),
            sidecar,
            &mut warnings,
        );
        // A road is optional in a sidecar: none there is the flat road, not an unknown one.
        let road = match (&a.road, recorded) {
            (Some(r), Some(rec)) if rec.road.as_deref() != Some(absolute(r).as_str()) => {
                warnings.push(format!(
                    "--road {r} given, the run drove on {} ({}): replaying on {r}",
                    rec.road.as_deref().unwrap_or("the flat road"),
                    sidecar.display()
                ));
                Some(r.clone())
            }
            (Some(r), _) => Some(r.clone()),
            (None, rec) => rec.and_then(|rec| rec.road.clone()),
        };
        let at = sidecar.display();
        let speed_kmh = match (a.speed_kmh, recorded) {
            (Some(v), Some(r)) => {
                if v != r.speed_kmh {
                    warnings.push(format!(
                    "--speed-kmh {v} given, the run started at {} km/h ({at}): replaying at {v} \
                     km/h",
                    r.speed_kmh
                ));
                }
                Some(v)
            }
            (v, None) => v,
            (None, Some(r)) => Some(r.speed_kmh),
        };
        let bar = match (a.bar, recorded) {
            (Some(b), Some(r)) => {
                if b != r.bar {
                    warnings.push(format!(
                        "--bar {} given, the run started with {} ({at}): replaying with {}",
                        bar_name(b),
                        bar_name(r.bar),
                        bar_name(b)
                    ));
                }
                Some(b)
            }
            (b, None) => b,
            (None, Some(r)) => Some(r.bar),
        };
        let allow_fault_injection = match recorded {
            Some(r) if a.allow_fault_injection && !r.allow_fault_injection => {
                warnings.push(format!(
                    "--allow-fault-injection given, the run did not allow fault injection ({at}): \
                 replaying with it allowed"
                ));
                true
            }
            Some(r) => a.allow_fault_injection || r.allow_fault_injection,
            None => a.allow_fault_injection,
        };
        Chosen {
            bus,
            config,
            vehicle,
            road,
            speed_kmh,
            bar,
            allow_fault_injection,
            defaulted,
            warnings,
        }
    }
}

/// The command line's name of a bar mode.
pub(super) fn bar_name(b: BarMode) -> &'static str {
    match b {
        BarMode::None => "none",
        BarMode::Passive => "passive",
        BarMode::Active => "active",
    }
}
