//! Line plots of runs, as SVG or PNG (chosen by the file's extension).

use crate::model::WHEEL_NAMES;
use crate::sim::Sample;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use std::path::Path;

/// One line on a panel.
#[derive(Debug, Clone, Default)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// (x, y) points.
    pub points: Vec<(f64, f64)>,
    /// How the line is drawn besides its colour, so that a plot reads in black and white.
    pub dash: Dash,
}

/// A line's pattern.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Dash {
    /// A solid line.
    #[default]
    Solid,
    /// Dashes of 10 pixels.
    Dashed,
    /// Dots.
    Dotted,
}

impl Dash {
    /// The pattern of the `k`-th of several runs drawn on one panel (solid, dashed, dotted,
    /// then round again).
    pub fn nth(k: usize) -> Self {
        [Self::Solid, Self::Dashed, Self::Dotted][k % 3]
    }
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
    pub limits: Vec<Limit>,
}

/// A horizontal line on a panel: a limit, over the whole time axis or over a window of it.
#[derive(Debug, Clone, PartialEq)]
pub struct Limit {
    /// Legend text (in an SVG also the line's `<title>`).
    pub label: String,
    /// Where the line is on the y axis.
    pub y: f64,
    /// The x range it covers (a check's window); `None`: the whole axis.
    pub window: Option<(f64, f64)>,
}

/// A limit line drawn, for marking it in an SVG: its label, window and the pixel coordinates
/// of its ends as the SVG backend writes them.
struct LimitMark {
    label: String,
    window: Option<(f64, f64)>,
    points: String,
}

/// Every 10th sample: plenty for a 1 ms run and keeps the files small.
fn thin(samples: &[Sample]) -> impl Iterator<Item = &Sample> {
    samples.iter().step_by(10)
}

/// The standard panels of a run (roll, wheel loads, trajectory, steering), each with one line
/// per labelled run (or per wheel for the loads).
pub fn run_panels(runs: &[(&str, &[Sample])]) -> Vec<Panel> {
    // Each run (a bar mode, in the paper's figures) in its own pattern as well as colour.
    let series = |f: &dyn Fn(&Sample) -> (f64, f64)| -> Vec<Series> {
        runs.iter()
            .enumerate()
            .map(|(r, (label, s))| Series {
                label: label.to_string(),
                points: thin(s).map(f).collect(),
                dash: Dash::nth(r),
            })
            .collect()
    };
    let mut loads = Vec::new();
    for (r, (label, s)) in runs.iter().enumerate() {
        for (k, wheel) in WHEEL_NAMES.iter().enumerate() {
            loads.push(Series {
                label: format!("{label} {wheel}"),
                points: thin(s).map(|x| (x.time, x.out.wheel_load[k])).collect(),
                dash: Dash::nth(r),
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
    let cannot =
        |e: Box<dyn std::error::Error>| anyhow::anyhow!("cannot draw {}: {e}", path.display());
    match path.extension().and_then(|e| e.to_str()) {
        Some("svg") => {
            let mut svg = String::new();
            let mut marks = Vec::new();
            draw(
                SVGBackend::with_string(&mut svg, size).into_drawing_area(),
                panels,
                cols,
                rows,
                &mut marks,
            )
            .map_err(cannot)?;
            std::fs::write(path, mark_limits(svg, &marks))
                .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))
        }
        Some("png") => draw(
            BitMapBackend::new(path, size).into_drawing_area(),
            panels,
            cols,
            rows,
            &mut Vec::new(),
        )
        .map_err(cannot),
        _ => anyhow::bail!("plot file {} must end in .svg or .png", path.display()),
    }
}

/// `s` with the characters XML gives a meaning escaped (for text and attribute values).
pub(super) fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// `svg` with each limit line wrapped in `<g class="limit">` with its label as `<title>` (a
/// tooltip in a browser) and its window as `data-from-s` and `data-to-s`, so that a reader or a
/// test finds it.
fn mark_limits(mut svg: String, marks: &[LimitMark]) -> String {
    let mut from = 0;
    for m in marks {
        let needle = format!("points=\"{}\"", m.points);
        let Some(at) = svg[from..].find(&needle).map(|k| k + from) else {
            continue;
        };
        let (Some(start), Some(len)) = (svg[..at].rfind("<polyline"), svg[at..].find("/>")) else {
            continue;
        };
        let end = at + len + 2;
        let window = m.window.map_or(String::new(), |(a, b)| {
            format!(" data-from-s=\"{a}\" data-to-s=\"{b}\"")
        });
        let open = format!(
            "<g class=\"limit\"{window}><title>{}</title>\n",
            xml_escape(&m.label)
        );
        svg.insert_str(end, "\n</g>");
        svg.insert_str(start, &open);
        from = end + open.len();
    }
    svg
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    panels: &[Panel],
    cols: usize,
    rows: usize,
    marks: &mut Vec<LimitMark>,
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
        for l in &panel.limits {
            (y0, y1) = (y0.min(l.y), y1.max(l.y));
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
        for l in &panel.limits {
            let red = RGBColor(200, 0, 0);
            // A window is drawn thicker: it is short, and the line over the whole axis is not.
            let (a, b, width) = match l.window {
                Some((a, b)) => (a.max(x0 - px), b.min(x1 + px), 3),
                None => (x0 - px, x1 + px, 1),
            };
            if a > b {
                continue;
            }
            chart
                .draw_series(LineSeries::new(
                    [(a, l.y), (b, l.y)],
                    red.stroke_width(width),
                ))?
                .label(l.label.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], red.stroke_width(width))
                });
            let ends = [(a, l.y), (b, l.y)].map(|p| chart.backend_coord(&p));
            marks.push(LimitMark {
                label: l.label.clone(),
                window: l.window,
                points: ends.iter().map(|(x, y)| format!("{x},{y} ")).collect(),
            });
        }
        for (k, s) in panel.series.iter().enumerate() {
            let style = Palette99::pick(k).to_rgba().stroke_width(2);
            let points = s.points.iter().copied();
            let legend = move |(x, y): (i32, i32)| vec![(x, y), (x + 18, y)];
            let drawn = match s.dash {
                Dash::Solid => chart.draw_series(LineSeries::new(points, style))?,
                Dash::Dashed => chart.draw_series(DashedLineSeries::new(points, 10, 6, style))?,
                Dash::Dotted => chart.draw_series(DashedLineSeries::new(points, 2, 5, style))?,
            };
            // The legend's sample in the same pattern (a gap of 0: solid).
            let (on, off) = match s.dash {
                Dash::Solid => (18, 0),
                Dash::Dashed => (5, 3),
                Dash::Dotted => (2, 3),
            };
            drawn
                .label(&s.label)
                .legend(move |p| DashedPathElement::new(legend(p), on, off, style));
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_windowed_limit_is_drawn_over_its_window_and_marked_in_the_svg() {
        let panel = Panel {
            title: "torque".into(),
            series: vec![Series {
                label: "front".into(),
                points: (0..=30).map(|k| (k as f64 * 0.1, k as f64)).collect(),
                ..Default::default()
            }],
            limits: vec![
                Limit {
                    label: "max [1, 2] s <= 20".into(),
                    y: 20.0,
                    window: Some((1.0, 2.0)),
                },
                Limit {
                    label: "max <= 25".into(),
                    y: 25.0,
                    window: None,
                },
            ],
            ..Default::default()
        };
        let path = std::env::temp_dir().join(format!("rollplant-plot-{}.svg", std::process::id()));
        plot_panels(&path, &[panel]).unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        let group = |title: &str| {
            let at = svg.find(&format!("<title>{title}</title>")).expect(title);
            let start = svg[..at].rfind("<g class=\"limit\"").unwrap();
            let end = at + svg[at..].find("</g>").unwrap();
            svg[start..end].to_owned()
        };
        let x_ends = |g: &str| -> (f64, f64) {
            let points = g
                .split("points=\"")
                .nth(1)
                .unwrap()
                .split('"')
                .next()
                .unwrap();
            let xs: Vec<f64> = points
                .split_whitespace()
                .map(|p| p.split(',').next().unwrap().parse().unwrap())
                .collect();
            (xs[0], xs[xs.len() - 1])
        };
        let windowed = group("max [1, 2] s &lt;= 20");
        assert!(
            windowed.contains("data-from-s=\"1\" data-to-s=\"2\""),
            "{windowed}"
        );
        let whole = group("max &lt;= 25");
        assert!(!whole.contains("data-from-s"), "{whole}");
        // The axis spans 3.3 s (3 s of data padded 5 % each side), the window 1 s of it.
        let (a, b) = x_ends(&windowed);
        let (a0, b0) = x_ends(&whole);
        let ratio = (b - a) / (b0 - a0);
        assert!((ratio - 1.0 / 3.3).abs() < 0.01, "{ratio}");
        assert!(((a - a0) / (b0 - a0) - 1.15 / 3.3).abs() < 0.01);
    }
}
