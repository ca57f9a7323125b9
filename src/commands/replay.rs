//! `rollplant replay`: a log recorded by `run --candump` replayed in lockstep, the outputs
//! checked bit for bit, with the run's start settings from the sidecar file `run` writes beside
//! its log ([`StartSettings`], `FILE.replay.toml`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use serde::{Deserialize, Serialize};

use super::args::BusArgs;
use crate::bus::BusProfile;
use crate::can::Frame;
use crate::can::candump::{CandumpLine, CandumpReader};
use crate::model::BarMode;
use crate::model::limits::SPEED_KMH;
use crate::plant::{
    Mismatch, Plant, ReplayError, ReplayReport, differing_signals, output_name, replay,
};

/// Options of `rollplant replay`.
#[derive(clap::Args)]
pub struct ReplayArgs {
    /// The candump log (from `rollplant run --candump`); the run's start settings are read from
    /// `FILE.replay.toml` beside it when it is there.
    #[arg(long, value_name = "FILE")]
    pub log: PathBuf,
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
fn kmh(mps: f64) -> f64 {
    (mps * 3.6 * 1e9).round() / 1e9
}

/// `path` made absolute (resolving links) where it exists, else as given.
pub fn absolute(path: &str) -> String {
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
struct Chosen {
    bus: Option<PathBuf>,
    config: Option<String>,
    vehicle: Option<String>,
    road: Option<String>,
    speed_kmh: Option<f64>,
    bar: Option<BarMode>,
    allow_fault_injection: bool,
    /// The options neither the command line nor a sidecar gave (left at their defaults).
    defaulted: Vec<&'static str>,
    /// The settings given on the command line that differ from the sidecar's, one line each.
    warnings: Vec<String>,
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

/// The settings from the command line and the sidecar (`recorded`).
fn choose(a: &ReplayArgs, recorded: Option<&StartSettings>, sidecar: &Path) -> Chosen {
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

/// The command line's name of a bar mode.
fn bar_name(b: BarMode) -> &'static str {
    match b {
        BarMode::None => "none",
        BarMode::Passive => "passive",
        BarMode::Active => "active",
    }
}

/// Reads the candump log at `path`: its records and the line of each in the file.
fn read_log(path: &Path) -> anyhow::Result<(Vec<CandumpLine>, Vec<usize>)> {
    let file =
        std::fs::File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
    let mut reader = CandumpReader::new(std::io::BufReader::new(file));
    let (mut records, mut lines) = (Vec::new(), Vec::new());
    while let Some(r) = reader.next() {
        records.push(r.with_context(|| format!("cannot read {}", path.display()))?);
        lines.push(reader.line());
    }
    Ok((records, lines))
}

/// A decoded value to at most 6 decimals (0.35, not 0.35000000000000003).
fn number(v: f64) -> String {
    let t = format!("{v:.6}");
    if t.contains('.') {
        t.trim_end_matches('0').trim_end_matches('.').to_owned()
    } else {
        t
    }
}

/// A frame's data as hex bytes, `01 A2 ..`.
fn hex(f: &Frame) -> String {
    let bytes: Vec<String> = f.data().iter().map(|b| format!("{b:02X}")).collect();
    bytes.join(" ")
}

/// The message a frame is, by name where the profile has it: `ROLL_STATE (0x200)`.
fn message(profile: &BusProfile, f: &Frame) -> String {
    match output_name(profile, f.can_id()) {
        Some(name) => format!("{name} (0x{})", f.can_id()),
        None => format!("0x{}", f.can_id()),
    }
}

/// One mismatch as text: where it is in the file, the message, both frames' data and the signals
/// that differ.
fn describe(
    profile: &BusProfile,
    m: &Mismatch,
    log: &Path,
    records: &[CandumpLine],
    lines: &[usize],
) -> String {
    let since_ns = records[m.record].timestamp_ns - records[0].timestamp_ns;
    let mut t = format!(
        "line {} of {}, tick {} ({:.3} s into the log): ",
        lines[m.record],
        log.display(),
        m.tick,
        since_ns as f64 * 1e-9
    );
    match (&m.recorded, &m.replayed) {
        (Some(a), Some(b)) => {
            let _ = write!(
                t,
                "{} recorded {}, replayed {}",
                message(profile, a),
                hex(a),
                hex(b)
            );
            if a.can_id() != b.can_id() {
                let _ = write!(t, " (the replay sent {} there)", message(profile, b));
            } else {
                let diffs = differing_signals(profile, a, b);
                if diffs.is_empty() {
                    t += "; no mapped signal differs (a counter, a checksum or unmapped bits)";
                } else {
                    let list: Vec<String> = diffs
                        .iter()
                        .map(|d| {
                            format!(
                                "{} ({}) recorded {} replayed {} {}",
                                d.signal,
                                d.quantity,
                                number(d.recorded),
                                number(d.replayed),
                                d.unit
                            )
                        })
                        .collect();
                    let _ = write!(t, "; signals that differ: {}", list.join(", "));
                }
            }
        }
        (Some(a), None) => {
            let _ = write!(
                t,
                "{} recorded {}, the replay sent no frame there",
                message(profile, a),
                hex(a)
            );
        }
        (None, Some(b)) => {
            let _ = write!(
                t,
                "the log has no frame before it, the replay sent {} {}",
                message(profile, b),
                hex(b)
            );
        }
        (None, None) => t += "no frame on either side",
    }
    t
}

/// A replay error, with log records named by their line in the file.
fn replay_error(e: ReplayError, log: &Path, lines: &[usize]) -> anyhow::Error {
    let line = |record: usize| {
        lines
            .get(record.saturating_sub(1))
            .copied()
            .unwrap_or(record)
    };
    let at = match &e {
        ReplayError::NoDirection(k) => format!(" (line {})", line(*k)),
        ReplayError::Backwards { record, .. } => format!(" (line {})", line(*record)),
        _ => String::new(),
    };
    anyhow::Error::new(e).context(format!("cannot replay {}{at}", log.display()))
}

/// Why a replay that did not match failed, most likely cause first.
fn failure(
    a: &ReplayArgs,
    chosen: &Chosen,
    recorded: bool,
    plant: &Plant,
    r: &ReplayReport,
    records: &[CandumpLine],
    lines: &[usize],
) -> String {
    let log = &a.log;
    let mut t = format!(
        "the replay does not reproduce the recorded outputs of {}: {} of {} output frames differ",
        log.display(),
        r.mismatch_count,
        r.compared
    );
    if r.fault_ctrl_frames > 0 && !chosen.allow_fault_injection {
        let _ = write!(
            t,
            "\n  likely cause: the log has {} FAULT_CTRL frame{} and fault injection was not \
             allowed, so the replay refused {}; if the run took faults over the bus (`run \
             --allow-fault-injection`), replay with --allow-fault-injection",
            r.fault_ctrl_frames,
            if r.fault_ctrl_frames == 1 { "" } else { "s" },
            if r.fault_ctrl_frames == 1 {
                "it"
            } else {
                "them"
            },
        );
    }
    if !chosen.warnings.is_empty() {
        let _ = write!(
            t,
            "\n  the command line overrode the run's start settings ({}); without those options \
             the replay takes the run's",
            chosen.warnings.join("; ")
        );
    }
    if !recorded {
        let s = plant.settings();
        let _ = write!(
            t,
            "\n  the run's start settings were not recorded (no {} beside the log; `rollplant \
             run --candump` writes one): this replay used {} ({} km/h, bar {}, fault injection \
             {}); the options that set them are --speed-kmh, --bar, --config, --vehicle, --bus \
             and --allow-fault-injection",
            sidecar_path(log).display(),
            if chosen.defaulted.is_empty() {
                "the settings given".to_owned()
            } else {
                format!("the defaults for {}", chosen.defaulted.join(", "))
            },
            kmh(s.speed),
            bar_name(s.bar_mode),
            if chosen.allow_fault_injection {
                "allowed"
            } else {
                "off"
            }
        );
    }
    if let Some(m) = r.mismatches.first() {
        let _ = write!(
            t,
            "\n  first difference: {}",
            describe(plant.profile(), m, log, records, lines)
        );
    }
    t
}

/// `rollplant replay`.
pub(super) fn command(a: ReplayArgs) -> anyhow::Result<()> {
    let (records, lines) = read_log(&a.log)?;
    let sidecar = sidecar_path(&a.log);
    let recorded = StartSettings::read_beside(&a.log)?;
    let chosen = choose(&a, recorded.as_ref(), &sidecar);
    for w in &chosen.warnings {
        eprintln!("warning: {w}");
    }
    let profile = BusProfile::load(chosen.bus.as_deref())
        .with_context(|| format!("cannot load the bus profile to replay {}", a.log.display()))?;
    // A speed the run took from its plant settings is left to them: km/h and back is not
    // always the same bits.
    let speed_kmh = match (a.speed_kmh, chosen.speed_kmh) {
        (None, Some(v)) if v == kmh(crate::config::load_plant(chosen.config.as_deref())?.speed) => {
            None
        }
        (_, v) => v,
    };
    let mut plant = crate::config::plant_from(
        std::sync::Arc::new(profile),
        chosen.config.as_deref(),
        chosen.vehicle.as_deref(),
        chosen.road.as_deref(),
        speed_kmh,
        chosen.bar,
    )?;
    if chosen.allow_fault_injection {
        plant.allow_fault_injection().map_err(anyhow::Error::msg)?;
    }
    if let Some(r) = &recorded {
        let s = plant.settings();
        eprintln!(
            "start settings from {}: speed {} km/h, bar {}, fault injection {}, recorded by \
             rollplant {}",
            sidecar.display(),
            kmh(s.speed),
            bar_name(s.bar_mode),
            if chosen.allow_fault_injection {
                "allowed"
            } else {
                "off"
            },
            r.rollplant_version
        );
        if r.dt_s != s.dt {
            eprintln!(
                "warning: the run stepped every {} s ({}), the plant settings now give {} s",
                r.dt_s,
                sidecar.display(),
                s.dt
            );
        }
        if r.rollplant_version != env!("CARGO_PKG_VERSION") {
            eprintln!(
                "warning: the log was recorded by rollplant {}, this is {}: a change to the \
                 model since can change the outputs",
                r.rollplant_version,
                env!("CARGO_PKG_VERSION")
            );
        }
    }
    let r = replay(&mut plant, &records).map_err(|e| replay_error(e, &a.log, &lines))?;
    println!(
        "replayed {} ticks, {} input frames; {} output frames compared, {} differ",
        r.ticks, r.inputs, r.compared, r.mismatch_count
    );
    for m in &r.mismatches {
        println!(
            "  {}",
            describe(plant.profile(), m, &a.log, &records, &lines)
        );
    }
    if r.mismatch_count > 0 {
        bail!(
            "{}",
            failure(
                &a,
                &chosen,
                recorded.is_some(),
                &plant,
                &r,
                &records,
                &lines
            )
        );
    }
    Ok(())
}
