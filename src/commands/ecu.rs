//! `rollplant ecu`: play the ECU against a plant on a bus, in real time, and report what came
//! back: the run's summary (as `simulate` prints it, from the decoded frames), the round-trip
//! latency and the ECU loop's timing; or, with `--role controller`, only the active-bar
//! controller.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{Context, bail};

use super::args::BusArgs;
use super::args::RtArgs;
use super::args::TransportArgs;
use super::recorder::CandumpFile;
use crate::can::candump::Direction;
use crate::ecu::{
    Controller, ControllerCounts, ControllerOnBus, EcuLog, EcuOnBus, EcuPlan, EcuReport,
    ROLL_TIMEOUT_S, SessionBus, SessionCase, SessionPhase, align_to_plant, run_session,
};
use crate::maneuver::SteeringRule;
use crate::model::BarMode;
use crate::model::limits::{CONNECT_TIMEOUT_S, RUN_DURATION_S, SPEED_KMH};
use crate::rt::{self, LoopConfig, RtOptions};

/// What the ECU plays and records; shared by `rollplant ecu` and `rollplant bench`.
#[derive(Debug, Clone, clap::Args)]
pub struct PlayArgs {
    /// Stabilizer bar asked for in PLANT_CTRL (default: passive; active with --controller pid).
    #[arg(long, value_parser = super::values::bar_mode())]
    pub bar: Option<BarMode>,
    /// ECU control law: none (steering only) or pid (active stabilizer bar from ROLL_STATE).
    #[arg(long, value_enum, default_value = "none")]
    pub controller: Controller,
    /// ECU settings file with the PID gains (default: the shipped hil-config/ecu.toml).
    #[arg(long, value_name = "FILE")]
    pub ecu_config: Option<String>,
    /// Model time of the run, s (default: the rule's).
    #[arg(long, value_name = "S",
          help = format!("Model time of the run, {} (default: the rule's)", RUN_DURATION_S.text()))]
    pub duration: Option<f64>,
    /// How long to wait for the plant, s.
    #[arg(long, default_value_t = 5.0, value_name = "S",
          help = format!("How long to wait for the plant, {}", CONNECT_TIMEOUT_S.text()))]
    pub connect_timeout: f64,
    /// Record every frame the ECU sent (T) and received (R) as a candump log.
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Which part of the ECU `rollplant ecu` plays.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum EcuRole {
    /// PLANT_CTRL, STEER_CMD along the rule, and ABAR_CMD with `--controller pid`.
    Driver,
    /// Only the active-bar controller: ABAR_CMD from ROLL_STATE, nothing else.
    Controller,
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
    /// What the ECU plays: the driver and the active-bar controller together (steering along
    /// the rule, PLANT_CTRL, ABAR_CMD with --controller pid), or only the controller (ABAR_CMD
    /// from ROLL_STATE, as the ECU under test of `rollplant test`).
    #[arg(long, value_enum, default_value = "driver")]
    pub role: EcuRole,
    /// With --role controller: no fail-safe when ROLL_STATE falls silent (a weak ECU that keeps
    /// controlling on the last roll it read).
    #[arg(long)]
    pub weak: bool,
    /// A named steering rule (paper-fig5, step-steer, ...) or a CSV file
    /// `time_s,road_wheel_angle_deg` (the driver role needs it).
    #[arg(long, value_name = "NAME|FILE", required_if_eq("role", "driver"))]
    pub maneuver: Option<String>,
    /// Speed set-point, km/h (default: the rule's, else 60).
    #[arg(long, value_name = "V",
          help = format!("Speed set-point, {} (default: the rule's, else 60)", SPEED_KMH.text()))]
    pub speed_kmh: Option<f64>,
    /// What to play.
    #[command(flatten)]
    pub play: PlayArgs,
    /// Real-time set-up of the ECU loop.
    #[command(flatten)]
    pub rt: RtArgs,
    /// Align the ECU loop to the plant: listen to its frames first, then release this many
    /// periods after their arrivals (0 to 1, 1 excluded; 0.5 without a value), so that the round
    /// trip does not depend on the random phase of two free-running loops.
    #[arg(long, value_name = "PERIODS", num_args = 0..=1, default_missing_value = "0.5",
          value_parser = crate::ecu::parse_offset)]
    pub align: Option<f64>,
}

/// Builds the plan and the case from the options.
pub fn plan_from(
    maneuver: &str,
    speed_kmh: Option<f64>,
    play: &PlayArgs,
) -> anyhow::Result<(EcuPlan, SessionCase)> {
    let rule = SteeringRule::load(maneuver)?;
    let speed_kmh = speed_kmh.or(rule.speed_kmh).unwrap_or(60.0);
    SPEED_KMH
        .check(speed_kmh)
        .map_err(|e| anyhow::anyhow!("--speed-kmh {e}"))?;
    let bar = match (play.controller, play.bar) {
        (Controller::Pid, None | Some(BarMode::Active)) => BarMode::Active,
        (Controller::Pid, Some(b)) => {
            bail!("--controller pid drives the active bar; it cannot run with --bar {b:?}")
        }
        (Controller::None, b) => b.unwrap_or(BarMode::Passive),
    };
    let duration_s = play.duration.unwrap_or(rule.duration_s);
    RUN_DURATION_S
        .check(duration_s)
        .map_err(|e| anyhow::anyhow!("--duration {e}"))?;
    CONNECT_TIMEOUT_S
        .check(play.connect_timeout)
        .map_err(|e| anyhow::anyhow!("--connect-timeout {e}"))?;
    let pid = match play.controller {
        Controller::Pid => Some(crate::config::load_ecu(play.ecu_config.as_deref())?),
        Controller::None => None,
    };
    let case = SessionCase {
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

/// `rollplant ecu`: opens the bus and runs a session until the run is complete (or `stop`).
pub fn run_ecu(
    args: &EcuArgs,
    stop: Arc<AtomicBool>,
    on_setup: impl FnOnce(&str),
) -> anyhow::Result<EcuReport> {
    let maneuver = args
        .maneuver
        .as_deref()
        .context("--maneuver is required (except with --role controller)")?;
    let (plan, case) = plan_from(maneuver, args.speed_kmh, &args.play)?;
    let profile = Arc::new(args.bus.load()?);
    let channel = args.transport.endpoint().log_name();
    let mut transport = args
        .transport
        .endpoint()
        .open(&EcuOnBus::filter(&profile))?;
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
        profile,
    };
    let report = session(
        plan,
        case,
        bus,
        &channel,
        &args.play,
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

/// `rollplant ecu --role controller`: the active-bar controller alone, until `--duration` (of
/// wall time) has passed or `stop`. Returns what it counted.
pub fn run_controller(
    args: &EcuArgs,
    stop: Arc<AtomicBool>,
    on_setup: impl FnOnce(&str),
) -> anyhow::Result<ControllerCounts> {
    let profile = Arc::new(args.bus.load()?);
    let transport = args
        .transport
        .endpoint()
        .open(&ControllerOnBus::filter(&profile))?;
    let pid = crate::config::load_ecu(args.play.ecu_config.as_deref())?;
    let timeout = (!args.weak).then_some(ROLL_TIMEOUT_S);
    let handler = ControllerOnBus::new(profile, transport, pid, timeout)?;
    let period_ns = (handler.tick_s() * 1e9).round() as u64;
    let config = LoopConfig {
        period_ns,
        releases: args
            .play
            .duration
            .map(|d| (d * 1e9 / period_ns as f64).ceil() as u64),
        overrun: rt::OverrunPolicy::Skip,
        ..LoopConfig::default()
    };
    let (setup, join) = rt::spawn_loop(
        args.rt.options(),
        rt::MonotonicClock::new(),
        config,
        handler,
        rt::LogSink::<()>::none(),
        stop,
    )?;
    on_setup(&format!(
        "{setup}role: controller (ABAR_CMD every {:.1} ms{})",
        period_ns as f64 / 1e6,
        if args.weak { ", no fail-safe" } else { "" }
    ));
    let outcome = join
        .join()
        .map_err(|_| anyhow::anyhow!("the controller loop thread panicked"))??;
    Ok(outcome.handler.counts())
}

/// Runs an ECU session, recording its frames to `play.record` (lines naming `interface`) if
/// asked: a record that could not be written fails the session.
#[allow(clippy::too_many_arguments)]
pub(super) fn session(
    plan: EcuPlan,
    case: SessionCase,
    bus: SessionBus,
    interface: &str,
    play: &PlayArgs,
    rt: RtOptions,
    phase: SessionPhase,
    stop: Arc<AtomicBool>,
    on_setup: impl FnOnce(&str),
) -> anyhow::Result<EcuReport> {
    let Some(path) = &play.record else {
        return run_session(plan, case, bus, None, rt, phase, stop, on_setup);
    };
    // The ECU's loop clock is CLOCK_MONOTONIC, and its record keeps those times.
    let record = Arc::new(Mutex::new(Some(CandumpFile::create(path, interface, 0)?)));
    let failed = Arc::new(Mutex::new(None::<String>));
    let consume = {
        let (record, failed) = (Arc::clone(&record), Arc::clone(&failed));
        move |r: EcuLog| {
            let (ns, frame, direction) = match r {
                EcuLog::In(t, f) => (t, f, Direction::Received),
                EcuLog::Out(t, f) => (t, f, Direction::Transmitted),
            };
            let mut record = record.lock().expect("record lock");
            if let Some(w) = record.as_mut()
                && let Err(e) = w.write(ns, frame, Some(direction))
            {
                *failed.lock().expect("record lock") = Some(e.to_string());
                *record = None;
            }
        }
    };
    let report = run_session(
        plan,
        case,
        bus,
        Some(Box::new(consume)),
        rt,
        phase,
        stop,
        on_setup,
    );
    if let Some(e) = failed.lock().expect("record lock").take() {
        bail!("writing the record failed: {e}");
    }
    if let Some(w) = record.lock().expect("record lock").take() {
        w.finish()?;
    }
    report
}

/// `rollplant ecu`: the report as text or JSON (or the controller's counts); a run that did
/// not reach its duration is an error.
pub(super) fn command(a: EcuArgs) -> anyhow::Result<()> {
    let stop = rt::stop_on_ctrl_c()?;
    if a.role == EcuRole::Controller {
        let counts = run_controller(&a, stop, |s| eprintln!("{s}"))?;
        if a.play.json {
            println!("{}", serde_json::to_string_pretty(&counts)?);
        } else {
            println!(
                "controller: {} ROLL_STATE read ({} bad), {} ABAR_CMD sent ({} send errors), \
                 fail-safe {} times, max torque {:.1} N m",
                counts.roll_frames,
                counts.bad_frames,
                counts.abar_sent,
                counts.send_errors,
                counts.fail_safe_entries,
                counts.max_torque_nm
            );
        }
        return Ok(());
    }
    let r = run_ecu(&a, stop, |s| eprintln!("{s}"))?;
    if a.play.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        print!("{}", r.text());
    }
    super::incomplete(r.complete, r.plant_lost_at_s)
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

    fn plan(extra: &[&str]) -> anyhow::Result<(EcuPlan, SessionCase)> {
        let a = args(extra);
        plan_from(a.maneuver.as_deref().unwrap(), a.speed_kmh, &a.play)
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
