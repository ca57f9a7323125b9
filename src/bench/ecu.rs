//! `rollplant ecu`: play the ECU against a plant on a bus, in real time, and report what came
//! back: the run's summary (as `simulate` prints it, from the decoded frames), the round-trip
//! latency and the ECU loop's timing.

use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{Context, bail};

use super::controller::Controller;
use super::ecu_on_bus::{EcuLog, EcuOnBus, EcuPlan};
use super::ecu_report::{Case, EcuReport};
use super::phase::{SessionPhase, align_to_plant, parse_offset};
use crate::bus::BusProfile;
use crate::bus::profile::BusArgs;
use crate::can::candump::{CandumpWriter, Direction, LogRecord};
use crate::can::transport::{Transport, TransportArgs};
use crate::maneuver::SteeringRule;
use crate::model::BarMode;
use crate::rt::LoopTiming;
use crate::rt::{self, LoopConfig, RtArgs, RtOptions};
use crate::sim::Summary;

/// The built-in PID's fail-safe: zero torque when no ROLL_STATE arrived for this long, s
/// (20 ROLL_STATE periods).
pub const ROLL_TIMEOUT_S: f64 = 0.02;

/// Frames the ECU's logging channel holds: about 4 s of both directions at the DBC's rates.
const LOG_CAPACITY: usize = 32_768;

/// What the ECU plays and records; shared by `rollplant ecu` and `rollplant bench`.
#[derive(Debug, Clone, clap::Args)]
pub struct PlayArgs {
    /// Stabilizer bar asked for in PLANT_CTRL (default: passive; active with --controller pid).
    #[arg(long, value_enum)]
    pub bar: Option<BarMode>,
    /// ECU control law: none (steering only) or pid (active stabilizer bar from ROLL_STATE).
    #[arg(long, value_enum, default_value = "none")]
    pub controller: Controller,
    /// ECU settings file with the PID gains (default: the shipped hil-config/ecu.toml).
    #[arg(long, value_name = "FILE")]
    pub ecu_config: Option<String>,
    /// Model time of the run, s (default: the rule's).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// How long to wait for the plant, s.
    #[arg(long, default_value_t = 5.0, value_name = "S")]
    pub connect_timeout: f64,
    /// Record every frame the ECU sent (T) and received (R) as a candump log.
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Options of `rollplant ecu`.
#[derive(Debug, Clone, clap::Args)]
pub struct EcuArgs {
    /// The bus.
    #[command(flatten)]
    pub transport: TransportArgs,
    /// The bus profile.
    #[command(flatten)]
    pub bus: BusArgs,
    /// A named steering rule (paper-fig5, step-steer, ...) or a CSV file
    /// `time_s,road_wheel_angle_deg`.
    #[arg(long, value_name = "NAME|FILE")]
    pub maneuver: String,
    /// Speed set-point, km/h (default: the rule's, else 60).
    #[arg(long, value_name = "V")]
    pub speed_kmh: Option<f64>,
    /// What to play.
    #[command(flatten)]
    pub play: PlayArgs,
    /// Real-time set-up of the ECU loop.
    #[command(flatten)]
    pub rt: RtArgs,
    /// Align the ECU loop to the plant: listen to its frames first, then release this many
    /// periods after their arrivals (0.5 without a value), so that the round trip does not depend
    /// on the random phase of two free-running loops.
    #[arg(long, value_name = "PERIODS", num_args = 0..=1, default_missing_value = "0.5",
          value_parser = parse_offset)]
    pub align: Option<f64>,
}

/// Builds the plan and the case from the options.
pub fn plan_from(
    maneuver: &str,
    speed_kmh: Option<f64>,
    play: &PlayArgs,
) -> anyhow::Result<(EcuPlan, Case)> {
    let rule = SteeringRule::load(maneuver)?;
    let speed_kmh = speed_kmh.or(rule.speed_kmh).unwrap_or(60.0);
    if !(1.0..=200.0).contains(&speed_kmh) {
        bail!("--speed-kmh {speed_kmh} is outside [1, 200] km/h");
    }
    let bar = match (play.controller, play.bar) {
        (Controller::Pid, None | Some(BarMode::Active)) => BarMode::Active,
        (Controller::Pid, Some(b)) => {
            bail!("--controller pid drives the active bar; it cannot run with --bar {b:?}")
        }
        (Controller::None, b) => b.unwrap_or(BarMode::Passive),
    };
    let duration_s = play.duration.unwrap_or(rule.duration_s);
    if !(duration_s > 0.0 && duration_s <= 3600.0) {
        bail!("--duration {duration_s} s is outside (0, 3600] s");
    }
    if !(play.connect_timeout > 0.0 && play.connect_timeout <= 600.0) {
        bail!(
            "--connect-timeout {} s is outside (0, 600] s",
            play.connect_timeout
        );
    }
    let pid = match play.controller {
        Controller::Pid => Some(crate::config::load_ecu(play.ecu_config.as_deref())?),
        Controller::None => None,
    };
    let case = Case {
        maneuver: rule.name.clone(),
        speed_kmh,
        bar,
        controller: play.controller,
        duration_s,
    };
    let plan = EcuPlan {
        rule,
        speed: speed_kmh / 3.6,
        bar,
        pid,
        duration_s,
        connect_timeout_s: play.connect_timeout,
        send_abar: true,
        roll_timeout_s: Some(ROLL_TIMEOUT_S),
    };
    Ok((plan, case))
}

/// Writes the ECU's frames as candump lines on the logging thread.
struct Recorder {
    writer: Option<CandumpWriter<std::io::BufWriter<std::fs::File>>>,
    interface: String,
    failed: Option<String>,
}

impl Recorder {
    fn consume(&mut self, record: EcuLog) {
        let (timestamp_ns, frame, direction) = match record {
            EcuLog::In(t, f) => (t, f, Direction::Received),
            EcuLog::Out(t, f) => (t, f, Direction::Transmitted),
        };
        let Some(writer) = &mut self.writer else {
            return;
        };
        let r = writer.write_record(&LogRecord {
            timestamp_ns,
            interface: self.interface.clone(),
            frame,
            direction: Some(direction),
        });
        if let Err(e) = r
            && self.failed.is_none()
        {
            self.failed = Some(e.to_string());
        }
    }
}

/// An open bus for an ECU session, with its names.
pub struct SessionBus {
    /// The transport.
    pub transport: Box<dyn Transport>,
    /// The bus as the report names it, e.g. `socketcan vcan0`.
    pub name: String,
    /// The interface name on the record's lines, e.g. `vcan0`.
    pub interface: String,
    /// The bus profile both sides speak.
    pub profile: Arc<BusProfile>,
}

/// Runs one ECU session on an open bus, recording to `record` if given, its loop's releases
/// placed by `phase`. `on_setup` gets the loop's real-time set-up report before the first tick.
#[allow(clippy::too_many_arguments)]
pub fn run_session(
    plan: EcuPlan,
    case: Case,
    bus: SessionBus,
    record: Option<&PathBuf>,
    rt: RtOptions,
    phase: SessionPhase,
    stop: Arc<AtomicBool>,
    on_setup: impl FnOnce(&str),
) -> anyhow::Result<EcuReport> {
    let handler = EcuOnBus::new(plan, bus.profile, bus.transport)?;
    let period_ns = (handler.tick_s() * 1e9).round() as u64;
    let recorder = match record {
        Some(path) => {
            let file = std::fs::File::create(path)
                .with_context(|| format!("cannot create {}", path.display()))?;
            Some(Arc::new(Mutex::new(Recorder {
                writer: Some(CandumpWriter::new(std::io::BufWriter::new(file))),
                interface: bus.interface.clone(),
                failed: None,
            })))
        }
        None => None,
    };
    let recording = recorder.is_some();
    let (sink, log_thread) = match &recorder {
        Some(r) => {
            let r = Arc::clone(r);
            let (sink, thread) =
                rt::spawn_logger(LOG_CAPACITY, Duration::from_millis(2), move |rec| {
                    r.lock().expect("recorder lock").consume(rec)
                })?;
            (sink, Some(thread))
        }
        None => (rt::LogSink::none(), None),
    };
    // The ECU sends along its rule by wall clock: after a stall it skips to where the rule is
    // now rather than bursting the missed commands at the plant (see `EcuOnBus`).
    let config = LoopConfig {
        period_ns,
        overrun: rt::OverrunPolicy::Skip,
        phase_anchor_ns: phase.anchor_ns,
        ..LoopConfig::default()
    };
    let (setup, join) = rt::spawn_loop(rt, rt::MonotonicClock::new(), config, handler, sink, stop)?;
    on_setup(&format!("{setup}bus: {}", bus.name));
    let outcome = join
        .join()
        .map_err(|_| anyhow::anyhow!("the ECU loop thread panicked"))??;
    if let Some(t) = log_thread {
        t.join()?;
    }
    if let Some(r) = recorder {
        let mut r = r.lock().expect("recorder lock");
        if let Some(e) = r.failed.take() {
            bail!("writing the record failed: {e}");
        }
        if let Some(w) = r.writer.take() {
            w.into_inner()?.flush()?;
        }
    }
    let ecu = outcome.handler;
    if let Some(e) = ecu.error() {
        return Err(e.into());
    }
    let counters = ecu.counters();
    let latency = ecu.latency();
    let (latency_us, latency_counts) = (latency.percentiles(), latency.counts());
    let expected_samples = ecu.expected_samples();
    let complete = ecu.is_complete();
    let plant_lost_at_s = ecu.plant_lost_at_s();
    let lost_roll_frames = ecu.lost_roll_frames();
    let steer_lag_ticks = ecu.steer_lag_ticks();
    let ambiguous_samples = ecu.ambiguous_samples();
    let not_on_bus = not_on_bus(ecu.profile());
    let frames_sent = names(ecu.profile().inputs(), &counters.sent);
    let frames_received = names(ecu.profile().outputs(), &counters.received);
    let run = ecu.into_samples();
    Ok(EcuReport {
        case,
        bus: bus.name,
        summary: (!run.is_empty()).then(|| Summary::of(&run)),
        not_on_bus,
        samples: run.len(),
        expected_samples,
        complete,
        plant_lost_at_s,
        lost_roll_frames,
        steer_lag_ticks,
        ambiguous_samples,
        latency_us,
        latency_counts,
        frames_sent,
        frames_received,
        bad_frames: counters.bad_frames,
        bus_errors: counters.send_errors + counters.recv_errors,
        error_frames: counters.error_frames,
        plant_faults: match counters.plant_faults {
            f if f == crate::bus::FaultBits::NONE => "none".to_owned(),
            f => format!("{f:?}"),
        },
        plant_overruns: counters.plant_overruns,
        ecu_loop: LoopTiming::of(&outcome.stats),
        phase,
        // Without a record the sink has no consumer and counts every record as dropped.
        log_dropped: if recording { outcome.log_dropped } else { 0 },
        run,
    })
}

/// The summary's figures whose quantities `profile` does not carry.
fn not_on_bus(profile: &BusProfile) -> Vec<&'static str> {
    use crate::bus::quantity::Output as O;
    let missing = |qs: &[O]| qs.iter().any(|q| profile.output_message(*q).is_none());
    [
        ("lateral acceleration", &[O::LateralAccel][..]),
        ("wheel loads", &O::WHEEL_LOADS[..]),
        (
            "load transfer",
            &[O::LoadTransferFront, O::LoadTransferRear][..],
        ),
        ("position", &[O::PositionX, O::PositionY][..]),
        ("speed", &[O::Speed][..]),
    ]
    .into_iter()
    .filter(|(_, qs)| missing(qs))
    .map(|(name, _)| name)
    .collect()
}

fn names(maps: &[crate::bus::MessageMap], counts: &[u64]) -> Vec<(String, u64)> {
    maps.iter()
        .zip(counts)
        .map(|(m, n)| (m.name().to_owned(), *n))
        .collect()
}

/// `rollplant ecu`: opens the bus and runs a session until the run is complete (or `stop`).
pub fn run_ecu(
    args: &EcuArgs,
    stop: Arc<AtomicBool>,
    on_setup: impl FnOnce(&str),
) -> anyhow::Result<EcuReport> {
    let (plan, case) = plan_from(&args.maneuver, args.speed_kmh, &args.play)?;
    let profile = Arc::new(args.bus.load()?);
    let channel = args
        .transport
        .channel
        .clone()
        .unwrap_or_else(|| args.transport.interface.to_string());
    let mut transport = args.transport.open(&EcuOnBus::filter(&profile))?;
    let phase = match args.align {
        Some(offset) => {
            // The plant's tick as the bus shows it: its most frequent message's period.
            let period_ns = profile
                .outputs()
                .iter()
                .map(|m| m.period().as_nanos() as u64)
                .min()
                .context("--align: the bus profile has no plant message to align to")?;
            let timeout = Duration::from_secs_f64(args.play.connect_timeout);
            align_to_plant(transport.as_mut(), period_ns, offset, timeout)?
        }
        None => SessionPhase::free(),
    };
    let bus = SessionBus {
        transport,
        name: match &args.transport.channel {
            Some(c) => format!("{} {c}", args.transport.interface),
            None => format!("{} (default channel)", args.transport.interface),
        },
        interface: channel,
        profile,
    };
    let report = run_session(
        plan,
        case,
        bus,
        args.play.record.as_ref(),
        args.rt.options(),
        phase,
        stop,
        on_setup,
    );
    if args.transport.interface == crate::can::transport::Interface::Virtual {
        // The in-process bus cannot reach a plant in another process.
        return report.context(
            "the virtual bus is in-process: run plant and ECU together with `rollplant bench`, \
             or give both --interface udp_multicast (or socketcan --channel vcan0)",
        );
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        ecu: EcuArgs,
    }

    fn args(extra: &[&str]) -> EcuArgs {
        let mut all = vec!["ecu", "--maneuver", "paper-fig5"];
        all.extend_from_slice(extra);
        Cli::try_parse_from(all).unwrap().ecu
    }

    fn plan(extra: &[&str]) -> anyhow::Result<(EcuPlan, Case)> {
        let a = args(extra);
        plan_from(&a.maneuver, a.speed_kmh, &a.play)
    }

    #[test]
    fn the_pid_drives_the_active_bar() {
        let (p, c) = plan(&["--controller", "pid"]).unwrap();
        assert_eq!((p.bar, c.bar), (BarMode::Active, BarMode::Active));
        assert!(p.pid.is_some());
        let e = plan(&["--controller", "pid", "--bar", "passive"]).unwrap_err();
        assert!(e.to_string().contains("--controller pid"), "{e}");
        let (p, _) = plan(&[]).unwrap();
        assert_eq!((p.bar, p.pid.is_none()), (BarMode::Passive, true));
        assert_eq!(p.duration_s, 8.0, "the rule's duration");
    }

    #[test]
    fn bad_options_are_clear_errors() {
        for (extra, says) in [
            (&["--speed-kmh", "250"][..], "--speed-kmh"),
            (&["--duration", "0"][..], "--duration"),
            (&["--connect-timeout", "0"][..], "--connect-timeout"),
            (
                &["--controller", "pid", "--ecu-config", "/nonexistent.toml"][..],
                "nonexistent",
            ),
        ] {
            let e = plan(extra).unwrap_err().to_string();
            assert!(e.contains(says), "{extra:?}: {e}");
        }
        let e = plan_from("no-such-rule", None, &args(&[]).play).unwrap_err();
        assert!(e.to_string().contains("unknown manoeuvre"), "{e}");
    }
}
