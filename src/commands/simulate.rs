//! `rollplant simulate`: a steering rule played offline, faster than real time, summarised;
//! its time series as CSV, plots, the frames the plant would have published as a candump log,
//! an MCAP recording. Exit status 3 when the car rolled over.

use std::path::PathBuf;

use anyhow::Context;

use super::RolledOver;
use super::args::{BusArgs, RoadArgs};
use super::model::{ModelArgs, check_duration};
use super::recorder::CandumpFile;
use crate::maneuver::SteeringRule;
use crate::model::limits::{RUN_DURATION_S, SPEED_KMH};
use crate::model::{BarMode, Vehicle};
use crate::report;
use crate::sim::{Ride, SimSettings, Summary, simulate};

/// Options of `rollplant simulate`.
#[derive(clap::Args)]
pub struct SimulateArgs {
    /// A named steering rule (paper-fig5, step-steer, slowly-increasing-steer, sine-with-dwell,
    /// fishhook, j-turn) or a CSV file `time_s,road_wheel_angle_deg`.
    #[arg(long, value_name = "NAME|FILE")]
    pub maneuver: String,
    /// Speed, km/h (default: the rule's, else 60).
    #[arg(long, value_name = "V",
          help = format!("Speed, {} (default: the rule's, else 60)", SPEED_KMH.text()))]
    pub speed_kmh: Option<f64>,
    /// Stabilizer bar.
    #[arg(long, value_parser = super::values::bar_mode(), default_value = "passive")]
    pub bar: BarMode,
    /// Simulated time, s (default: the rule's).
    #[arg(long, value_name = "S",
          help = format!("Simulated time, {} (default: the rule's)", RUN_DURATION_S.text()))]
    pub duration: Option<f64>,
    /// Let the car coast instead of holding its speed.
    #[arg(long)]
    pub coast: bool,
    /// Write the time series as CSV.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Write plots (.svg or .png).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Write the frames the plant would have published, as a candump log (interface vcan0,
    /// times from 0 s).
    #[arg(long, value_name = "FILE")]
    pub candump: Option<PathBuf>,
    /// Record the run as an MCAP file, as `run --mcap` does (times from 0 s).
    #[arg(long, value_name = "FILE")]
    pub mcap: Option<PathBuf>,
    /// Sample rate of the MCAP recording, Hz; it must divide 1 / --dt.
    #[arg(long, value_name = "HZ", default_value_t = 100.0)]
    pub foxglove_rate: f64,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// The vehicle and the step.
    #[command(flatten)]
    pub model: ModelArgs,
    /// The road.
    #[command(flatten)]
    pub road: RoadArgs,
    /// The bus profile for --candump and --mcap.
    #[command(flatten)]
    pub bus: BusArgs,
}

/// `rollplant simulate`.
pub(super) fn command(a: SimulateArgs) -> anyhow::Result<()> {
    let vehicle = a.road.apply(a.model.vehicle()?)?;
    let rule = SteeringRule::load(&a.maneuver)?;
    let speed_kmh = a.speed_kmh.or(rule.speed_kmh).unwrap_or(60.0);
    SPEED_KMH
        .check(speed_kmh)
        .map_err(|e| anyhow::anyhow!("--speed-kmh {e}"))?;
    let settings = SimSettings {
        speed: speed_kmh / 3.6,
        bar_mode: a.bar,
        hold_speed: !a.coast,
        dt: a.model.dt,
        duration: check_duration(a.duration.unwrap_or(rule.duration_s))?,
    };
    let started = std::time::Instant::now();
    let (samples, _) = simulate(&vehicle, &rule, &settings)?;
    let wall = started.elapsed().as_secs_f64();
    let summary = Summary::of_vehicle(&samples, vehicle.params().body.rollover_roll_rad);
    // The ride on a road (on the flat road of the paper a straight run has none to speak of,
    // and the Figure 5 turn is judged by its roll).
    let ride = match vehicle.road() {
        Some(_) => Some(
            Ride::of(&samples, vehicle.static_loads())?
                .at_seats(&samples, &vehicle.params().seats)?,
        ),
        None => None,
    };
    if let Some(path) = &a.csv {
        let file = std::fs::File::create(path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        report::write_csv(&mut std::io::BufWriter::new(file), &samples)?;
    }
    if let Some(path) = &a.plot {
        report::plot_panels(path, &report::run_panels(&[(rule.name.as_str(), &samples)]))?;
    }
    if let Some(path) = &a.candump {
        write_candump(path, &vehicle, &a.bus.load()?, &samples, settings.dt)?;
    }
    if let Some(path) = &a.mcap {
        let profile = std::sync::Arc::new(a.bus.load()?);
        let frames = crate::plant::offline_frames(&vehicle, &profile, &samples, settings.dt);
        let inputs = crate::model::Inputs::new(settings.bar_mode, settings.speed);
        crate::live::write_offline_mcap(
            path,
            &profile,
            (a.foxglove_rate, settings.dt),
            vehicle.params(),
            &samples,
            inputs,
            &frames,
        )?;
    }
    if a.json {
        let mut json = serde_json::to_value(&summary)?;
        if let Some(ride) = &ride {
            json["ride"] = serde_json::to_value(ride)?;
        }
        println!("{}", serde_json::to_string_pretty(&json)?);
    } else {
        println!(
            "{} at {speed_kmh} km/h, {}, {} s: {}",
            rule.name,
            settings.bar_mode.label(),
            settings.duration,
            rule.label
        );
        if let Some(road) = &a.road.road {
            println!("on the road {road}");
        }
        print!("{}", summary.text());
        if let Some(ride) = &ride {
            print!("{}", ride.text());
        }
        println!(
            "ran {:.0}x faster than real time",
            settings.duration / wall.max(1e-9)
        );
    }
    match summary.rolled_over_at_s {
        Some(t) => Err(RolledOver(t).into()),
        None => Ok(()),
    }
}

/// The frames the plant would have published for `samples`, as a candump log at `path`
/// (interface vcan0, times from 0 s).
fn write_candump(
    path: &std::path::Path,
    vehicle: &Vehicle,
    profile: &crate::bus::BusProfile,
    samples: &[crate::sim::Sample],
    dt: f64,
) -> anyhow::Result<()> {
    let mut w = CandumpFile::create(path, "vcan0", 0)?;
    for (t, frame) in crate::plant::offline_frames(vehicle, profile, samples, dt) {
        w.write(t, frame, None)?;
    }
    w.finish()?;
    Ok(())
}
