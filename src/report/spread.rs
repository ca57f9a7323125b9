//! Plots of one quantity over many runs (a campaign's variants), as SVG: the quantity against a
//! varied parameter (a point per run, the failing ones marked) and its distribution (a
//! histogram, the failing runs' share stacked on top). Each run's point is a `<g class="run
//! pass">` or `<g class="run fail">` with the run's name as its `<title>` (a tooltip in a
//! browser), so that a reader or a test finds it.

use super::plot::xml_escape;
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::Path;

/// One run's point.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// The varied parameter's value (for a parameter of names: the name's index in
    /// [`Scatter::x_names`]).
    pub x: f64,
    /// The quantity.
    pub y: f64,
    /// Whether the run failed.
    pub failed: bool,
    /// The run's name (the point's tooltip).
    pub label: String,
}

/// One chart: a quantity against one varied parameter.
#[derive(Debug, Clone, Default)]
pub struct Scatter {
    /// Title above the chart.
    pub title: String,
    /// X axis label (the parameter).
    pub x_label: String,
    /// Y axis label (the quantity).
    pub y_label: String,
    /// The runs.
    pub points: Vec<Point>,
    /// The parameter's names when it takes names (x = 0, 1, ... is each name), else empty.
    pub x_names: Vec<String>,
    /// Horizontal lines with their labels: the quantity's bounds.
    pub limits: Vec<(String, f64)>,
}

/// One chart: a quantity's distribution over the runs.
#[derive(Debug, Clone, Default)]
pub struct Histogram {
    /// Title above the chart.
    pub title: String,
    /// X axis label (the quantity).
    pub x_label: String,
    /// Each run's value and whether the run failed.
    pub values: Vec<(f64, bool)>,
    /// Vertical lines with their labels: the quantity's bounds.
    pub limits: Vec<(String, f64)>,
}

/// The colour of the runs that passed, and of those that failed.
const PASS: RGBColor = RGBColor(40, 90, 200);
const FAIL: RGBColor = RGBColor(210, 30, 30);
const LIMIT: RGBColor = RGBColor(120, 0, 0);

type DrawResult<T> = Result<T, Box<dyn std::error::Error>>;

/// Draws `charts` side by side, two to a row, into the SVG file `path`.
pub fn plot_scatters(path: &Path, charts: &[Scatter]) -> anyhow::Result<()> {
    write_grid(path, charts.len(), |root, marks| {
        for (area, chart) in root.split_evenly(grid(charts.len())).iter().zip(charts) {
            draw_scatter(area, chart, marks)?;
        }
        Ok(())
    })
}

/// Draws `charts` side by side, two to a row, into the SVG file `path`.
pub fn plot_histograms(path: &Path, charts: &[Histogram]) -> anyhow::Result<()> {
    write_grid(path, charts.len(), |root, _| {
        for (area, chart) in root.split_evenly(grid(charts.len())).iter().zip(charts) {
            draw_histogram(area, chart)?;
        }
        Ok(())
    })
}

/// Rows and columns for `n` charts.
fn grid(n: usize) -> (usize, usize) {
    let cols = if n > 1 { 2 } else { 1 };
    (n.div_ceil(cols).max(1), cols)
}

type Area<'a> = DrawingArea<SVGBackend<'a>, plotters::coord::Shift>;

/// A run's point as drawn: pixel position, failed, name.
struct Mark {
    at: (i32, i32),
    failed: bool,
    label: String,
}

fn write_grid(
    path: &Path,
    n: usize,
    draw: impl FnOnce(&Area, &mut Vec<Mark>) -> DrawResult<()>,
) -> anyhow::Result<()> {
    if path.extension().and_then(|e| e.to_str()) != Some("svg") {
        anyhow::bail!("plot file {} must end in .svg", path.display());
    }
    let (rows, cols) = grid(n);
    let size = (560 * cols as u32, 380 * rows as u32);
    let mut svg = String::new();
    let mut marks = Vec::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE)
            .map_err(|e| anyhow::anyhow!("cannot draw {}: {e}", path.display()))?;
        draw(&root, &mut marks)
            .map_err(|e| anyhow::anyhow!("cannot draw {}: {e}", path.display()))?;
        root.present()
            .map_err(|e| anyhow::anyhow!("cannot draw {}: {e}", path.display()))?;
    }
    let points = marks_svg(&marks);
    match svg.rfind("</svg>") {
        Some(end) => svg.insert_str(end, &points),
        None => svg += &points,
    }
    std::fs::write(path, svg).map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))
}

/// The runs' points: a circle for a pass, a cross for a failure (drawn last, on top).
fn marks_svg(marks: &[Mark]) -> String {
    let mut out = String::new();
    let passed = marks.iter().filter(|m| !m.failed);
    let failed = marks.iter().filter(|m| m.failed);
    for m in passed.chain(failed) {
        let (x, y) = m.at;
        let title = xml_escape(&m.label);
        if m.failed {
            let _ = writeln!(
                out,
                "<g class=\"run fail\"><title>{title}</title><path d=\"M{} {}L{} {}M{} {}L{} {}\" \
                 stroke=\"#d21e1e\" stroke-width=\"2\"/></g>",
                x - 4,
                y - 4,
                x + 4,
                y + 4,
                x - 4,
                y + 4,
                x + 4,
                y - 4
            );
        } else {
            let _ = writeln!(
                out,
                "<g class=\"run pass\"><title>{title}</title><circle cx=\"{x}\" cy=\"{y}\" r=\"3\" \
                 fill=\"#285ac8\" fill-opacity=\"0.6\"/></g>"
            );
        }
    }
    out
}

/// `[lo, hi]` padded by 5 % (or by 1 around a single value).
fn padded(lo: f64, hi: f64) -> (f64, f64) {
    let pad = if hi - lo < 1e-12 {
        1.0_f64.max(hi.abs() * 0.05)
    } else {
        0.05 * (hi - lo)
    };
    (lo - pad, hi + pad)
}

fn bounds(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((a, b)) => Some((a.min(v), b.max(v))),
        })
}

fn draw_scatter(area: &Area, s: &Scatter, marks: &mut Vec<Mark>) -> DrawResult<()> {
    let Some((x0, x1)) = bounds(s.points.iter().map(|p| p.x)) else {
        return Ok(());
    };
    let (y0, y1) = bounds(
        s.points
            .iter()
            .map(|p| p.y)
            .chain(s.limits.iter().map(|l| l.1)),
    )
    .unwrap_or((0.0, 1.0));
    let (x0, x1) = if s.x_names.is_empty() {
        padded(x0, x1)
    } else {
        (-0.5, s.x_names.len() as f64 - 0.5)
    };
    let (y0, y1) = padded(y0, y1);
    let mut chart = ChartBuilder::on(area)
        .caption(&s.title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    let names = &s.x_names;
    let name_of = |x: &f64| {
        let k = x.round();
        match names.get(k as usize) {
            Some(n) if (x - k).abs() < 1e-6 && k >= 0.0 => n.clone(),
            _ => String::new(),
        }
    };
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(&s.x_label).y_desc(&s.y_label);
    if !names.is_empty() {
        mesh.x_labels(names.len() * 2 + 1)
            .x_label_formatter(&name_of);
    }
    mesh.draw()?;
    for (label, y) in &s.limits {
        chart
            .draw_series(LineSeries::new([(x0, *y), (x1, *y)], LIMIT.stroke_width(2)))?
            .label(label.as_str())
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], LIMIT.stroke_width(2)));
    }
    let (pass, fail) =
        s.points.iter().fold(
            (0, 0),
            |(p, f), pt| {
                if pt.failed { (p, f + 1) } else { (p + 1, f) }
            },
        );
    chart
        .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
        .label(format!("passed ({pass})"))
        .legend(|(x, y)| Circle::new((x + 9, y), 3, PASS.filled()));
    chart
        .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
        .label(format!("failed ({fail})"))
        .legend(|(x, y)| Cross::new((x + 9, y), 4, FAIL.stroke_width(2)));
    for p in &s.points {
        marks.push(Mark {
            at: chart.backend_coord(&(p.x, p.y)),
            failed: p.failed,
            label: p.label.clone(),
        });
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()?;
    Ok(())
}

/// `values` in about the square root of their number of bins (5 to 30) over `[lo, hi]` (their
/// range): the first bin's left edge, the bins' width, and per bin the runs that passed and
/// those that failed.
fn bin(values: &[(f64, bool)], lo: f64, hi: f64) -> (f64, f64, Vec<(usize, usize)>) {
    let bins = ((values.len() as f64).sqrt().round() as usize).clamp(5, 30);
    let (a, b) = if hi - lo < 1e-12 {
        padded(lo, hi)
    } else {
        (lo, hi)
    };
    let width = (b - a) / bins as f64;
    let mut counts = vec![(0usize, 0usize); bins];
    for &(v, failed) in values {
        if !v.is_finite() {
            continue;
        }
        let k = (((v - a) / width) as usize).min(bins - 1);
        if failed {
            counts[k].1 += 1;
        } else {
            counts[k].0 += 1;
        }
    }
    (a, width, counts)
}

fn draw_histogram(area: &Area, h: &Histogram) -> DrawResult<()> {
    let Some((lo, hi)) = bounds(h.values.iter().map(|v| v.0)) else {
        return Ok(());
    };
    let (a, width, counts) = bin(&h.values, lo, hi);
    let b = a + width * counts.len() as f64;
    let top = counts.iter().map(|(p, f)| p + f).max().unwrap_or(1).max(1) as f64;
    let (x0, x1) = bounds([a, b].into_iter().chain(h.limits.iter().map(|l| l.1)))
        .map(|(x0, x1)| padded(x0, x1))
        .unwrap_or((a, b));
    let mut chart = ChartBuilder::on(area)
        .caption(&h.title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(50)
        .build_cartesian_2d(x0..x1, 0.0..top * 1.1)?;
    chart
        .configure_mesh()
        .x_desc(&h.x_label)
        .y_desc("runs")
        .draw()?;
    for (k, &(pass, fail)) in counts.iter().enumerate() {
        let (l, r) = (a + k as f64 * width, a + (k + 1) as f64 * width);
        let (p, f) = (pass as f64, fail as f64);
        chart.draw_series([
            Rectangle::new([(l, 0.0), (r, p)], PASS.mix(0.7).filled()),
            Rectangle::new([(l, p), (r, p + f)], FAIL.mix(0.8).filled()),
        ])?;
    }
    chart
        .draw_series(std::iter::empty::<Rectangle<(f64, f64)>>())?
        .label("passed")
        .legend(|(x, y)| Rectangle::new([(x, y - 4), (x + 12, y + 4)], PASS.filled()));
    chart
        .draw_series(std::iter::empty::<Rectangle<(f64, f64)>>())?
        .label("failed")
        .legend(|(x, y)| Rectangle::new([(x, y - 4), (x + 12, y + 4)], FAIL.filled()));
    for (label, x) in &h.limits {
        chart
            .draw_series(LineSeries::new(
                [(*x, 0.0), (*x, top * 1.1)],
                LIMIT.stroke_width(2),
            ))?
            .label(label.as_str())
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], LIMIT.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_run_is_a_point_marked_with_its_verdict_and_name_inside_the_chart() {
        let dir = std::env::temp_dir().join(format!("rollplant-spread-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("s.svg");
        let points: Vec<Point> = (0..20)
            .map(|k| Point {
                x: 1500.0 + 30.0 * k as f64,
                y: 3.0 + 0.1 * k as f64,
                failed: k >= 15,
                label: format!("case#{k}"),
            })
            .collect();
        let chart = Scatter {
            title: "max_roll_deg".into(),
            x_label: "mass".into(),
            y_label: "deg".into(),
            points,
            x_names: Vec::new(),
            limits: vec![("<= 4.4".into(), 4.4)],
        };
        plot_scatters(&path, &[chart.clone(), chart]).unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        assert_eq!(svg.matches("<g class=\"run pass\">").count(), 30);
        assert_eq!(svg.matches("<g class=\"run fail\">").count(), 10);
        assert!(svg.contains("<title>case#17</title>"));
        // The second chart's points lie in the right half of the 1120-pixel-wide grid.
        let xs: Vec<i32> = svg
            .match_indices("<circle cx=\"")
            .filter_map(|(k, m)| {
                let rest = &svg[k + m.len()..];
                rest[..rest.find('"')?].parse().ok()
            })
            .collect();
        assert!(xs.iter().filter(|&&x| x > 560).count() >= 15, "{xs:?}");
        assert!(xs.iter().all(|&x| (0..1120).contains(&x)), "{xs:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_histogram_counts_every_run_once() {
        let dir = std::env::temp_dir().join(format!("rollplant-hist-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("h.svg");
        let values = (0..100).map(|k| (k as f64, k >= 90)).collect();
        let h = Histogram {
            title: "t".into(),
            x_label: "x".into(),
            values,
            limits: vec![("<= 90".into(), 90.0)],
        };
        let (a, width, counts) = bin(&h.values, 0.0, 99.0);
        assert_eq!((a, counts.len()), (0.0, 10));
        assert!((width - 9.9).abs() < 1e-12);
        assert_eq!(counts.iter().map(|(p, f)| p + f).sum::<usize>(), 100);
        assert_eq!(counts[9], (0, 10));
        assert_eq!(counts[0], (10, 0));
        plot_histograms(&path, &[h]).unwrap();
        assert!(std::fs::read_to_string(&path).unwrap().contains("&lt;= 90"));
        assert!(plot_histograms(&dir.join("h.png"), &[]).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
