//! `rollplant bench`: the plant (`rollplant run`) and the ECU (`rollplant ecu`) together in one
//! process, each in its own real-time loop, over vcan0 when it exists and otherwise over the
//! in-process virtual bus; the run's summary beside the offline `simulate` of the same case, the
//! round-trip latency and both loops' timing.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use serde::Serialize;

use super::args::{RtArgs, TransportArgs};
use super::ecu::{PlayArgs, plan_from, session};
use super::run::{RunArgs, RunSummary};
use crate::can::transport::{IdFilter, Interface, NoCanReason, OpenError, SocketCan};
use crate::ecu::{
    Controller, EcuOnBus, EcuReport, SessionBus, SessionCase, SessionPhase, ecu_rt_options,
};
use crate::maneuver::SteeringRule;
use crate::model::limits::SPEED_KMH;
use crate::model::{Vehicle, VehicleParams};
use crate::rt::{Clock, MonotonicClock};
use crate::sim::{Figure, SimSettings, Summary, simulate};

/// The SocketCAN interface the bench uses when it exists.
pub const BENCH_VCAN: &str = "vcan0";

/// Options of `rollplant bench`.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchArgs {
    /// CAN interface (default: socketcan on vcan0 when it exists, else the in-process virtual bus).
    #[arg(long, value_enum)]
    pub interface: Option<Interface>,
    /// Channel for --interface (vcan0, a multicast group, a virtual bus name).
    #[arg(long, requires = "interface")]
    pub channel: Option<String>,
    /// The bus profile (plant and ECU speak the same one).
    #[command(flatten)]
    pub bus: super::args::BusArgs,
    /// A named steering rule or a CSV file `time_s,road_wheel_angle_deg`.
    #[arg(long, default_value = "paper-fig5", value_name = "NAME|FILE")]
    pub maneuver: String,
    /// Speed, km/h.
    #[arg(long, default_value_t = 75.0, value_name = "V", help = format!("Speed, {}", SPEED_KMH.text()))]
    pub speed_kmh: f64,
    /// What the ECU plays.
    #[command(flatten)]
    pub play: PlayArgs,
    /// The plant's settings and vehicle files.
    #[command(flatten)]
    pub files: super::args::PlantFilesArgs,
    /// The road.
    #[command(flatten)]
    pub road: super::args::RoadArgs,
    /// Write every frame the plant read (R) and sent (T) as a candump log, and the run's start
    /// settings beside it as FILE.replay.toml (what `rollplant replay` needs).
    #[arg(long, value_name = "FILE")]
    pub plant_candump: Option<PathBuf>,
    /// Write the plant's state of every tick as CSV.
    #[arg(long, value_name = "FILE")]
    pub plant_csv: Option<PathBuf>,
    /// Recording and streaming of the plant (MCAP, PlotJuggler).
    #[command(flatten)]
    pub live: super::args::LiveArgs,
    /// Real-time set-up of the plant loop (the ECU loop gets the same, on --ecu-cpu).
    #[command(flatten)]
    pub rt: RtArgs,
    /// CPU for the ECU loop (default: CPU 0 when the plant is pinned elsewhere).
    #[arg(long, value_name = "N")]
    pub ecu_cpu: Option<usize>,
    /// The ECU loop releases this many periods after the plant's (both run on one clock), so
    /// the round trip is the same in every run; 0 to 1 (1 excluded).
    #[arg(long, value_name = "PERIODS", default_value = "0.5", value_parser = crate::ecu::parse_offset)]
    pub ecu_phase: f64,
    /// SCHED_FIFO priority of the ECU loop, 1 to 99 (default: one below the plant's, so that when both
    /// are due the plant runs first).
    #[arg(long, value_name = "P", value_parser = clap::value_parser!(i32).range(1..=99))]
    pub ecu_priority: Option<i32>,
}

/// What `rollplant bench` reports.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// The bus, and why it was chosen.
    pub bus: String,
    /// The ECU's view of the run.
    pub ecu: EcuReport,
    /// The same case offline (`simulate`, no ECU and no controller).
    pub offline: Summary,
    /// The plant's summary: its loop timing, frames and faults.
    pub plant: RunSummary,
}

impl BenchReport {
    /// The report as text.
    pub fn text(&self) -> String {
        let mut t = format!("bus: {}\n\n{}", self.bus, self.ecu.text());
        if let Some(s) = &self.ecu.summary {
            let o = &self.offline;
            let offline = if self.ecu.case.controller == Controller::None {
                "simulate"
            } else {
                "simulate, no controller"
            };
            t += &format!(
                "\n                      {:>12}   {offline}\n\
                 max |roll|            {:>8.3} deg   {:.3} deg\n",
                "bench", s.max_roll_deg, o.max_roll_deg,
            );
            t += &if self.ecu.not_on_bus.contains(&Figure::WheelLoads) {
                format!(
                    "min wheel load        {:>8}       {:.1} N ({}; not on this bus)\n",
                    "n/a", o.min_wheel_load.load_n, o.min_wheel_load.wheel,
                )
            } else {
                format!(
                    "min wheel load        {:>8.1} N     {:.1} N ({} / {})\n",
                    s.min_wheel_load.load_n,
                    o.min_wheel_load.load_n,
                    s.min_wheel_load.wheel,
                    o.min_wheel_load.wheel,
                )
            };
        }
        t += &format!("\nplant loop\n{}", self.plant.text());
        t
    }
}

/// The bus the bench uses, and a note on why.
pub fn choose_bus(args: &BenchArgs) -> (TransportArgs, String) {
    if let Some(interface) = args.interface {
        let t = TransportArgs {
            interface,
            channel: args.channel.clone(),
        };
        return (t, "as asked".into());
    }
    let probe = IdFilter::only(&[]);
    match SocketCan::open(BENCH_VCAN, &probe) {
        Ok(_) => (
            TransportArgs {
                interface: Interface::Socketcan,
                channel: Some(BENCH_VCAN.into()),
            },
            format!("{BENCH_VCAN} exists"),
        ),
        Err(e) => {
            let why = match e {
                OpenError::NoCan {
                    reason: NoCanReason::NoKernelCan,
                    ..
                } => "this kernel has no SocketCAN, errno 97".to_owned(),
                OpenError::NoCan {
                    reason: NoCanReason::NoSuchInterface,
                    ..
                } => format!("no interface {BENCH_VCAN}, errno 19"),
                other => other.to_string(),
            };
            (
                TransportArgs {
                    interface: Interface::Virtual,
                    channel: Some(format!("rollplant-bench-{}", std::process::id())),
                },
                format!("no {BENCH_VCAN} ({why}): the in-process virtual bus instead"),
            )
        }
    }
}

/// How long a `bench --foxglove` run lasts without `--duration`, s of model time: a rule's own
/// (8 s for paper-fig5) ends before a viewer is open.
pub const FOXGLOVE_DURATION_S: f64 = 60.0;

/// Runs the plant and the ECU together until the run is complete (or `stop`). With
/// `--foxglove` and no `--duration` the run lasts [`FOXGLOVE_DURATION_S`]. `on_setup` gets
/// each loop's set-up report.
pub fn run_bench(
    args: &BenchArgs,
    stop: Arc<AtomicBool>,
    mut on_setup: impl FnMut(&str),
) -> anyhow::Result<BenchReport> {
    let mut play = args.play.clone();
    if let (Some(addr), None) = (&args.live.foxglove, play.duration) {
        play.duration = Some(FOXGLOVE_DURATION_S);
        on_setup(&format!(
            "bench: --foxglove without --duration: the run lasts {FOXGLOVE_DURATION_S} s, time to \
             open ws://{addr} in Foxglove (--duration sets it)"
        ));
    }
    let (plan, case) = plan_from(&args.maneuver, Some(args.speed_kmh), &play)?;
    let (transport, why) = choose_bus(args);
    let channel = transport
        .channel
        .clone()
        .unwrap_or_else(|| transport.interface.to_string());
    let bus_name = format!("{} {channel}", transport.interface);
    let offline = offline(args, &case, plan.rule.clone())?;
    // Both loops' releases go on one grid of this process's CLOCK_MONOTONIC: the plant's at the
    // anchor, the ECU's `ecu_phase` periods later.
    let anchor_ns = MonotonicClock::new().now_ns();
    let period_ns =
        (crate::config::load_plant(args.files.config.as_deref())?.dt * 1e9).round() as u64;

    let run_args = RunArgs {
        transport: transport.clone(),
        bus: args.bus.clone(),
        files: args.files.clone(),
        road: args.road.clone(),
        speed_kmh: Some(case.speed_kmh),
        bar: Some(case.bar),
        duration: None,
        csv: args.plant_csv.clone(),
        candump: args.plant_candump.clone(),
        json: false,
        allow_fault_injection: false,
        rt: args.rt.clone(),
        live: args.live.clone(),
        phase_anchor_ns: Some(anchor_ns),
    };
    let plant_stop = Arc::new(AtomicBool::new(false));
    let (setup, plant) = super::run::start(run_args, Arc::clone(&plant_stop))?;
    on_setup(&format!("plant:\n{setup}"));

    let profile = Arc::new(args.bus.load()?);
    let ecu_bus = transport.endpoint().open(&EcuOnBus::filter(&profile));
    let ecu_rt = ecu_rt_options(args.rt.options(), args.ecu_cpu, args.ecu_priority);
    let mut phase = SessionPhase::after_plant(anchor_ns, period_ns, args.ecu_phase);
    phase.how += &match (args.rt.options().fifo_priority, ecu_rt.fifo_priority) {
        (Some(p), Some(e)) => format!("; SCHED_FIFO priority plant {p}, ECU {e} (if granted)"),
        _ => "; no SCHED_FIFO (--no-fifo)".into(),
    };
    let ecu = ecu_bus.map_err(anyhow::Error::from).and_then(|transport| {
        let bus = SessionBus {
            transport,
            name: bus_name.clone(),
            profile,
        };
        session(
            plan,
            case,
            bus,
            &channel,
            &args.play,
            ecu_rt,
            phase,
            stop,
            |s| on_setup(&format!("ECU:\n{s}")),
        )
    });
    plant_stop.store(true, Ordering::Release);
    let plant = plant
        .join()
        .map_err(|_| anyhow::anyhow!("the plant thread panicked"))?;
    let ecu = ecu?;
    Ok(BenchReport {
        bus: format!("{bus_name} ({why})"),
        ecu,
        offline,
        plant: plant?,
    })
}

/// The same case offline, as `rollplant simulate` runs it.
fn offline(args: &BenchArgs, case: &SessionCase, rule: SteeringRule) -> anyhow::Result<Summary> {
    let settings = crate::config::load_plant(args.files.config.as_deref())?;
    let params = match &args.files.vehicle {
        Some(path) => crate::config::load_vehicle_for_step(path, settings.dt)?,
        None => VehicleParams::paper(),
    };
    let sim = SimSettings {
        speed: case.speed_kmh / 3.6,
        bar_mode: case.bar,
        hold_speed: settings.hold_speed,
        dt: settings.dt,
        duration: case.duration_s,
    };
    let vehicle = args.road.apply(Vehicle::new(params))?;
    let (samples, _) = simulate(&vehicle, &rule, &sim)?;
    Ok(Summary::of(&samples))
}

/// `rollplant bench`: the report as text or JSON; a run that did not reach its duration is an
/// error.
pub(super) fn command(a: BenchArgs) -> anyhow::Result<()> {
    let stop = crate::rt::stop_on_ctrl_c()?;
    let r = run_bench(&a, stop, |s| eprintln!("{s}"))?;
    if a.play.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        print!("{}", r.text());
    }
    super::incomplete(r.ecu.complete, r.ecu.plant_lost_at_s)
}
