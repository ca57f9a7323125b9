//! `rollplant reproduce`: the paper's four cases beside its figures, the table, the JSON and
//! plots like its Figures 6-11.

use std::path::PathBuf;

use super::model::{DEFAULT_VEHICLE, ModelArgs, check_duration, load_vehicle};
use crate::maneuver::SteeringRule;
use crate::model::Vehicle;
use crate::model::limits::RUN_DURATION_S;
use crate::report;

/// Options of `rollplant reproduce`.
#[derive(clap::Args)]
pub struct ReproduceArgs {
    /// Folder for the figures, the table and the JSON.
    #[arg(long, default_value = "out/reproduce", value_name = "DIR")]
    pub out: PathBuf,
    /// Print the cases as JSON.
    #[arg(long)]
    pub json: bool,
    /// Simulated time per case, s.
    #[arg(long, default_value_t = 8.0, value_name = "S",
          help = format!("Simulated time per case, {}", RUN_DURATION_S.text()))]
    pub duration: f64,
    /// The vehicle and the step.
    #[command(flatten)]
    pub model: ModelArgs,
}

/// `rollplant reproduce`.
pub(super) fn command(a: ReproduceArgs) -> anyhow::Result<()> {
    let vehicle = a.model.vehicle()?;
    let rule = SteeringRule::load("paper-fig5")?;
    let duration = check_duration(a.duration)?;
    let cases = report::reproduce(&vehicle, &rule, a.model.dt, duration)?;
    // With another vehicle file, the paper reading's table beside it.
    let paper = match &a.model.vehicle {
        Some(_) => Some(report::reproduce(
            &Vehicle::new(load_vehicle(None, a.model.dt)?),
            &rule,
            a.model.dt,
            duration,
        )?),
        None => None,
    };
    let files = report::write_figures(&cases, &a.out)?;
    let table = report::reproduce_table(&cases);
    let json = match &paper {
        Some(p) => serde_json::json!({ "cases": cases, "paper_reading_cases": p }),
        None => serde_json::json!({ "cases": cases }),
    };
    let json = serde_json::to_string_pretty(&json)?;
    std::fs::write(a.out.join("reproduce.md"), &table)?;
    std::fs::write(a.out.join("reproduce.json"), &json)?;
    if a.json {
        println!("{json}");
        // stdout is the JSON; what was written beside it goes to stderr.
        eprintln!(
            "reproduce: wrote {} files into {} (figures 6-11, reproduce.md, reproduce.json)",
            files.len() + 2,
            a.out.display()
        );
    } else {
        println!("Steering: {}\n", rule.label);
        if let Some(p) = &paper {
            println!("Paper reading ({DEFAULT_VEHICLE}):\n");
            print!("{}", report::reproduce_table(p));
            println!(
                "\n{}:\n",
                a.model.vehicle.as_deref().unwrap_or(DEFAULT_VEHICLE)
            );
        }
        print!("{table}");
        println!(
            "\nThe 75 km/h loads follow the abstract (the bar raises the minimum load); the results text swaps them once."
        );
        println!(
            "Figures 6-11 and the table: {}",
            files
                .iter()
                .map(|f| f.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    Ok(())
}
