//! The analysis's plots: roll against lateral acceleration, the handling diagram, wheel loads,
//! and the ride's frequency responses (a Bode plot of magnitudes).

use super::{BODE_LINES, VehicleAnalysis};
use crate::model::{BarMode, WHEEL_NAMES};
use crate::report::{Dash, Panel, Series, plot_panels};
use std::path::{Path, PathBuf};

/// Writes `roll-vs-ay`, `handling-diagram`, `wheel-loads-vs-ay` and `ride-bode` into `dir` as
/// SVG and PNG, one line per vehicle and bar setting (wheel loads: per wheel too); returns the
/// files.
pub fn write_plots(analyses: &[VehicleAnalysis], dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)?;
    let bar = |b: BarMode| match b {
        BarMode::None => "no bar",
        BarMode::Passive => "passive",
        BarMode::Active => "active",
    };
    let mut roll = Vec::new();
    let mut handling = Vec::new();
    let mut loads = Vec::new();
    let mut bode: Vec<Vec<Series>> = vec![Vec::new(); BODE_LINES.len()];
    for a in analyses {
        let name = Path::new(&a.vehicle)
            .file_stem()
            .map_or(a.vehicle.clone(), |s| s.to_string_lossy().into_owned());
        for c in &a.cornering {
            let g = a.gravity_mps2;
            let pts = &c.sweep.points;
            let label = format!("{name}, {}", bar(c.bar));
            // Each bar mode in its own pattern as well as colour.
            let dash = Dash::nth(c.bar as usize);
            let series = |f: &dyn Fn(&super::steady_state::SteadyPoint) -> f64| Series {
                label: label.clone(),
                points: pts.iter().map(|p| (p.lateral_accel / g, f(p))).collect(),
                dash,
            };
            roll.push(series(&|p| p.roll.to_degrees()));
            handling.push(series(&|p| p.road_wheel_angle.to_degrees()));
            for (k, wheel) in WHEEL_NAMES.iter().enumerate() {
                loads.push(Series {
                    label: format!("{label} {wheel}"),
                    points: pts
                        .iter()
                        .map(|p| (p.lateral_accel / g, p.wheel_load[k]))
                        .collect(),
                    dash,
                });
            }
        }
        for r in &a.ride {
            for (panel, line) in bode.iter_mut().zip(&r.bode) {
                panel.push(Series {
                    label: format!("{name}, {}", bar(r.bar)),
                    points: line
                        .iter()
                        .map(|&(f, h)| (f.log10(), 20.0 * h.log10()))
                        .collect(),
                    dash: Dash::nth(r.bar as usize),
                });
            }
        }
    }
    let speed = analyses.first().map_or(0.0, |a| a.speed_kmh);
    let panel = |title: &str, y: &str, series| Panel {
        title: format!("{title} ({speed:.0} km/h, steady state)"),
        x_label: "lateral acceleration (g)".into(),
        y_label: y.into(),
        series,
        ..Default::default()
    };
    let bode: Vec<Panel> = BODE_LINES
        .iter()
        .zip(bode)
        .map(|(&(title, unit), series)| Panel {
            title: format!("{title} ({speed:.0} km/h)"),
            x_label: "log10 f (Hz)".into(),
            y_label: format!("|H| (dB re 1 {unit})"),
            series,
            ..Default::default()
        })
        .collect();
    let mut written = Vec::new();
    for ext in ["svg", "png"] {
        let path = dir.join(format!("ride-bode.{ext}"));
        plot_panels(&path, &bode)?;
        written.push(path);
    }
    for (file, p) in [
        ("roll-vs-ay", panel("Roll angle", "roll (deg)", roll)),
        (
            "handling-diagram",
            panel("Handling diagram", "road-wheel angle (deg)", handling),
        ),
        (
            "wheel-loads-vs-ay",
            panel("Vertical wheel loads", "load (N)", loads),
        ),
    ] {
        for ext in ["svg", "png"] {
            let path = dir.join(format!("{file}.{ext}"));
            plot_panels(&path, std::slice::from_ref(&p))?;
            written.push(path);
        }
    }
    Ok(written)
}
