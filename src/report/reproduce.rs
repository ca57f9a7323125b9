//! The paper's four cases (60 and 75 km/h, with and without the bar), run side by side with
//! the figures the paper prints, and its Figures 6-11.

use super::plot::{Panel, plot_panels, run_panels};
use crate::maneuver::SteeringRule;
use crate::model::{BarMode, NonFiniteState, Vehicle};
use crate::sim::{Sample, SimSettings, Summary, simulate};
use serde::Serialize;
use std::path::Path;

/// One of the paper's cases with its printed results.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperCase {
    /// Speed, km/h.
    pub speed_kmh: f64,
    /// Bar setting.
    pub bar: BarMode,
    /// The paper's maximum roll angle, deg.
    pub max_roll_deg: f64,
    /// The paper's minimum vertical wheel load, N.
    pub min_wheel_load_n: f64,
}

/// The paper's results (section 3.2). At 75 km/h the text swaps the two loads once; this follows
/// the abstract and case 1, where the bar raises the minimum load.
pub const PAPER_CASES: [PaperCase; 4] = [
    PaperCase {
        speed_kmh: 60.0,
        bar: BarMode::None,
        max_roll_deg: 7.1,
        min_wheel_load_n: 1385.0,
    },
    PaperCase {
        speed_kmh: 60.0,
        bar: BarMode::Passive,
        max_roll_deg: 6.5,
        min_wheel_load_n: 2068.0,
    },
    PaperCase {
        speed_kmh: 75.0,
        bar: BarMode::None,
        max_roll_deg: 9.0,
        min_wheel_load_n: 485.0,
    },
    PaperCase {
        speed_kmh: 75.0,
        bar: BarMode::Passive,
        max_roll_deg: 8.2,
        min_wheel_load_n: 1162.0,
    },
];

/// One case as the model gives it, beside the paper.
#[derive(Debug, Clone, Serialize)]
pub struct ReproducedCase {
    /// Speed, km/h.
    pub speed_kmh: f64,
    /// Bar setting.
    pub bar: BarMode,
    /// Model's maximum |roll|, deg.
    pub max_roll_deg: f64,
    /// Model's minimum wheel load, N.
    pub min_wheel_load_n: f64,
    /// Which wheel.
    pub min_wheel: &'static str,
    /// The paper's maximum roll, deg.
    pub paper_max_roll_deg: f64,
    /// The paper's minimum wheel load, N.
    pub paper_min_wheel_load_n: f64,
    /// Model minus paper, deg.
    pub roll_error_deg: f64,
    /// Model over paper minus one.
    pub load_error_ratio: f64,
    /// The model's whole summary.
    pub summary: Summary,
    /// The run itself (not serialised).
    #[serde(skip)]
    pub samples: Vec<Sample>,
}

/// Runs the four cases with `rule` (the reconstructed Figure 5) at step `dt` for `duration` s.
pub fn reproduce(
    vehicle: &Vehicle,
    rule: &SteeringRule,
    dt: f64,
    duration: f64,
) -> Result<Vec<ReproducedCase>, NonFiniteState> {
    PAPER_CASES
        .iter()
        .map(|c| {
            let s = SimSettings {
                speed: c.speed_kmh / 3.6,
                bar_mode: c.bar,
                hold_speed: true,
                dt,
                duration,
            };
            let (samples, _) = simulate(vehicle, rule, &s)?;
            let summary = Summary::of_vehicle(&samples, vehicle.params().body.rollover_roll_rad);
            Ok(ReproducedCase {
                speed_kmh: c.speed_kmh,
                bar: c.bar,
                max_roll_deg: summary.max_roll_deg,
                min_wheel_load_n: summary.min_wheel_load.load_n,
                min_wheel: summary.min_wheel_load.wheel,
                paper_max_roll_deg: c.max_roll_deg,
                paper_min_wheel_load_n: c.min_wheel_load_n,
                roll_error_deg: summary.max_roll_deg - c.max_roll_deg,
                load_error_ratio: summary.min_wheel_load.load_n / c.min_wheel_load_n - 1.0,
                summary,
                samples,
            })
        })
        .collect()
}

impl ReproducedCase {
    fn label(&self) -> &'static str {
        match self.bar {
            BarMode::None => "no bar",
            BarMode::Passive => "passive bar",
            BarMode::Active => "active bar",
        }
    }
}

/// Writes the paper's Figures 6-11 (roll, wheel loads, trajectory at 60 and 75 km/h, both bar
/// settings on each) into `dir` as SVG and PNG; returns the files written.
pub fn write_figures(
    cases: &[ReproducedCase],
    dir: &Path,
) -> anyhow::Result<Vec<std::path::PathBuf>> {
    std::fs::create_dir_all(dir)?;
    let mut written = Vec::new();
    for (first_figure, speed) in [(6, 60.0), (9, 75.0)] {
        let runs: Vec<(&str, &[Sample])> = cases
            .iter()
            .filter(|c| c.speed_kmh == speed)
            .map(|c| (c.label(), c.samples.as_slice()))
            .collect();
        let panels = run_panels(&runs);
        for (k, (panel, name)) in panels
            .iter()
            .zip(["roll", "wheel-loads", "trajectory"])
            .enumerate()
        {
            let fig = first_figure + k;
            let mut p: Panel = panel.clone();
            p.title = format!("Figure {fig} ({speed:.0} km/h): {}", p.title);
            for ext in ["svg", "png"] {
                let path = dir.join(format!("fig{fig}-{name}-{speed:.0}kmh.{ext}"));
                plot_panels(&path, std::slice::from_ref(&p))?;
                written.push(path);
            }
        }
    }
    Ok(written)
}
