//! `rollplant replay`: a log recorded by `run --candump` replayed in lockstep, the outputs
//! checked bit for bit, with the run's start settings from the sidecar file `run` writes beside
//! its log ([`StartSettings`], `FILE.replay.toml`, read and chosen in [`super::sidecar`]).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::sidecar::{Chosen, StartOptions, StartSettings, bar_name, kmh, sidecar_path};
use crate::bus::BusProfile;
use crate::can::Frame;
use crate::can::candump::{CandumpLine, CandumpReader};
use crate::plant::{
    Mismatch, Plant, ReplayError, ReplayReport, differing_signals, output_name, replay,
};
use anyhow::{Context, bail};

/// Options of `rollplant replay`.
#[derive(clap::Args)]
pub struct ReplayArgs {
    /// The candump log (from `rollplant run --candump`); the run's start settings are read from
    /// `FILE.replay.toml` beside it when it is there.
    #[arg(long, value_name = "FILE")]
    pub log: PathBuf,
    /// The run's start settings, where they differ from the sidecar's (or there is none).
    #[command(flatten)]
    pub start: StartOptions,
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
    let chosen = a.start.choose(recorded.as_ref(), &sidecar);
    for w in &chosen.warnings {
        eprintln!("warning: {w}");
    }
    let profile = BusProfile::load(chosen.bus.as_deref())
        .with_context(|| format!("cannot load the bus profile to replay {}", a.log.display()))?;
    // A speed the run took from its plant settings is left to them: km/h and back is not
    // always the same bits.
    let speed_kmh = match (a.start.speed_kmh, chosen.speed_kmh) {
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
