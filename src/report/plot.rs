//! Line plots of runs, as SVG or PNG (chosen by the file's extension).

use crate::model::WHEEL_NAMES;
use crate::sim::Sample;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// One line on a panel.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// (x, y) points.
    pub points: Vec<(f64, f64)>,
}

/// One chart.
#[derive(Debug, Clone, Default)]
pub struct Panel {
    /// Title above the chart.
    pub title: String,
    /// X axis label.
    pub x_label: String,
    /// Y axis label.
    pub y_label: String,
    /// The lines.
    pub series: Vec<Series>,
    /// X ranges shaded behind the lines (e.g. fault windows).
    pub bands: Vec<(f64, f64)>,
    /// Horizontal lines with their labels (e.g. a test's limits).
    pub limits: Vec<(String, f64)>,
}

/// Every 10th sample: plenty for a 1 ms run and keeps the files small.
fn thin(samples: &[Sample]) -> impl Iterator<Item = &Sample> {
    samples.iter().step_by(10)
}

/// The standard panels of a run (roll, wheel loads, trajectory, steering), each with one line
/// per labelled run (or per wheel for the loads).
pub fn run_panels(runs: &[(&str, &[Sample])]) -> Vec<Panel> {
    let series = |f: &dyn Fn(&Sample) -> (f64, f64)| -> Vec<Series> {
        runs.iter()
            .map(|(label, s)| Series {
                label: label.to_string(),
                points: thin(s).map(f).collect(),
            })
            .collect()
    };
    let mut loads = Vec::new();
    for (label, s) in runs {
        for (k, wheel) in WHEEL_NAMES.iter().enumerate() {
            loads.push(Series {
                label: format!("{label} {wheel}"),
                points: thin(s).map(|x| (x.time, x.out.wheel_load[k])).collect(),
            });
        }
    }
    vec![
        Panel {
            title: "Roll angle".into(),
            x_label: "time (s)".into(),
            y_label: "roll (deg)".into(),
            series: series(&|x| (x.time, x.out.roll.to_degrees())),
            ..Default::default()
        },
        Panel {
            title: "Vertical wheel loads".into(),
            x_label: "time (s)".into(),
            y_label: "load (N)".into(),
            series: loads,
            ..Default::default()
        },
        Panel {
            title: "Trajectory".into(),
            x_label: "X (m)".into(),
            y_label: "Y (m)".into(),
            series: series(&|x| (x.out.x, x.out.y)),
            ..Default::default()
        },
        Panel {
            title: "Road-wheel angle".into(),
            x_label: "time (s)".into(),
            y_label: "angle (deg)".into(),
            series: series(&|x| (x.time, x.out.road_wheel_angle.to_degrees())),
            ..Default::default()
        },
    ]
}

/// Draws the panels in a grid into `path` (`.svg` or `.png`).
pub fn plot_panels(path: &Path, panels: &[Panel]) -> anyhow::Result<()> {
    let cols = if panels.len() > 1 { 2 } else { 1 };
    let rows = panels.len().div_ceil(cols);
    let size = (640 * cols as u32, 420 * rows as u32);
    match path.extension().and_then(|e| e.to_str()) {
        Some("svg") => draw(
            SVGBackend::new(path, size).into_drawing_area(),
            panels,
            cols,
            rows,
        ),
        Some("png") => draw(
            BitMapBackend::new(path, size).into_drawing_area(),
            panels,
            cols,
            rows,
        ),
        _ => anyhow::bail!("plot file {} must end in .svg or .png", path.display()),
    }
    .map_err(|e| anyhow::anyhow!("cannot draw {}: {e}", path.display()))
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    panels: &[Panel],
    cols: usize,
    rows: usize,
) -> Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    for (area, panel) in root.split_evenly((rows, cols)).iter().zip(panels) {
        let all = panel.series.iter().flat_map(|s| s.points.iter());
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for &(x, y) in all {
            (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
        }
        for (_, y) in &panel.limits {
            (y0, y1) = (y0.min(*y), y1.max(*y));
        }
        if x0 > x1 {
            continue;
        }
        let pad = |a: f64, b: f64| if b - a < 1e-9 { 1.0 } else { 0.05 * (b - a) };
        let (px, py) = (pad(x0, x1), pad(y0, y1));
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(55)
            .build_cartesian_2d(x0 - px..x1 + px, y0 - py..y1 + py)?;
        chart
            .configure_mesh()
            .x_desc(&panel.x_label)
            .y_desc(&panel.y_label)
            .draw()?;
        let (ylo, yhi) = (y0 - py, y1 + py);
        for &(a, b) in &panel.bands {
            chart.draw_series(std::iter::once(Rectangle::new(
                [(a, ylo), (b, yhi)],
                RGBColor(255, 180, 80).mix(0.3).filled(),
            )))?;
        }
        for (label, y) in &panel.limits {
            let red = RGBColor(200, 0, 0);
            chart
                .draw_series(LineSeries::new(
                    [(x0 - px, *y), (x1 + px, *y)],
                    red.stroke_width(1),
                ))?
                .label(label.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], red));
        }
        for (k, s) in panel.series.iter().enumerate() {
            let color = Palette99::pick(k).to_rgba();
            chart
                .draw_series(LineSeries::new(
                    s.points.iter().copied(),
                    color.stroke_width(2),
                ))?
                .label(&s.label)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::LowerRight)
            .draw()?;
    }
    root.present()?;
    Ok(())
}
