//! `rollplant analyze`: the vehicle's modes, steady-state cornering and closed-form checks, as
//! text or JSON, with plots.

use std::path::PathBuf;

use super::model::{DEFAULT_VEHICLE, PHYSICAL_VEHICLE, load_vehicle};
use crate::model::limits::{MODEL_STEP_S, SPEED_KMH};
use crate::model::{BarMode, Vehicle, VehicleParams};

/// Options of `rollplant analyze`.
#[derive(clap::Args)]
pub struct AnalyzeArgs {
    /// Speed, km/h.
    #[arg(long, default_value_t = 75.0, value_name = "V", help = format!("Speed, {}", SPEED_KMH.text()))]
    pub speed_kmh: f64,
    /// Stabilizer bar (the cornering is also given without one).
    #[arg(long, value_parser = super::values::bar_mode(), default_value = "passive")]
    pub bar: BarMode,
    /// Vehicle parameter file; repeat for several (default: the two shipped files,
    /// hil-config/vehicle.toml and hil-config/vehicle-physical.toml).
    #[arg(long, value_name = "FILE")]
    pub vehicle: Vec<String>,
    /// Integration step the RK4 stability is judged at, s.
    #[arg(long, default_value_t = 0.001, value_name = "S",
          help = format!("Integration step the RK4 stability is judged at, {}", MODEL_STEP_S.text()))]
    pub dt: f64,
    /// Print the analysis as JSON.
    #[arg(long)]
    pub json: bool,
    /// Folder for the plots (roll and wheel loads against lateral acceleration, handling
    /// diagram).
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
}

/// `rollplant analyze`.
pub(super) fn command(a: AnalyzeArgs) -> anyhow::Result<()> {
    SPEED_KMH
        .check(a.speed_kmh)
        .map_err(|e| anyhow::anyhow!("--speed-kmh {e}"))?;
    let vehicles: Vec<(String, VehicleParams)> = if a.vehicle.is_empty() {
        let paper = load_vehicle(None, a.dt)?; // checks --dt's range too
        let physical = VehicleParams::physical();
        crate::config::check_steppable(PHYSICAL_VEHICLE, &physical, a.dt)?;
        vec![
            (DEFAULT_VEHICLE.to_string(), paper),
            (PHYSICAL_VEHICLE.to_string(), physical),
        ]
    } else {
        a.vehicle
            .iter()
            .map(|path| Ok((path.clone(), load_vehicle(Some(path), a.dt)?)))
            .collect::<anyhow::Result<_>>()?
    };
    let analyses = vehicles
        .iter()
        .map(|(name, p)| {
            crate::analysis::analyze(name, &Vehicle::new(p.clone()), a.speed_kmh, a.bar, a.dt)
        })
        .collect::<Result<Vec<_>, _>>()?;
    let files = match &a.plot {
        Some(dir) => crate::analysis::write_plots(&analyses, dir)?,
        None => Vec::new(),
    };
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({ "vehicles": analyses }))?
        );
    } else {
        for analysis in &analyses {
            println!("{}", analysis.text());
        }
        if !files.is_empty() {
            println!(
                "Plots: {}",
                files
                    .iter()
                    .map(|f| f.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }
    Ok(())
}
