//! SVG histograms of the loop timing (plotters, SVG backend): one panel per metric, both axes
//! logarithmic so that the kernel's millisecond tail shows beside the microsecond bulk.

use std::path::Path;

use hdrhistogram::Histogram;
use plotters::prelude::*;

use crate::rt::RtError;

const BINS_PER_DECADE: f64 = 20.0;
const LOWEST_US: f64 = 0.1;

/// Counts of `histogram` (ns) in logarithmic microsecond bins: (lower edge, upper edge, count).
fn log_bins(histogram: &Histogram<u64>) -> Vec<(f64, f64, u64)> {
    let mut bins: Vec<(f64, f64, u64)> = Vec::new();
    for v in histogram.iter_recorded() {
        let us = (v.value_iterated_to() as f64 / 1_000.0).max(LOWEST_US);
        let index = ((us / LOWEST_US).log10() * BINS_PER_DECADE).floor();
        let lower = LOWEST_US * 10f64.powf(index / BINS_PER_DECADE);
        let upper = LOWEST_US * 10f64.powf((index + 1.0) / BINS_PER_DECADE);
        match bins.last_mut() {
            Some(last) if last.0 == lower => last.2 += v.count_at_value(),
            _ => bins.push((lower, upper, v.count_at_value())),
        }
    }
    bins
}

/// Writes one histogram panel per `(title, histogram)` (values in ns) to the SVG file `path`.
pub fn write_svg_histograms(
    path: &Path,
    panels: &[(&str, &Histogram<u64>)],
) -> Result<(), RtError> {
    let fail = |reason: String| RtError::Svg {
        path: path.to_path_buf(),
        reason,
    };
    let height = 300 * panels.len().max(1) as u32;
    let root = SVGBackend::new(path, (900, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
    for (area, (title, histogram)) in root
        .split_evenly((panels.len().max(1), 1))
        .iter()
        .zip(panels)
    {
        let bins = log_bins(histogram);
        let x_max = bins.last().map_or(10.0, |b| b.1).max(10.0);
        let y_max = bins.iter().map(|b| b.2).max().unwrap_or(1).max(1) as f64 * 2.0;
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!("{title} ({} samples)", histogram.len()),
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(55)
            .build_cartesian_2d((LOWEST_US..x_max).log_scale(), (0.5f64..y_max).log_scale())
            .map_err(|e| fail(e.to_string()))?;
        chart
            .configure_mesh()
            .x_desc("microseconds")
            .y_desc("ticks")
            .draw()
            .map_err(|e| fail(e.to_string()))?;
        chart
            .draw_series(bins.iter().map(|&(lower, upper, count)| {
                Rectangle::new(
                    [(lower, 0.5), (upper, count as f64)],
                    BLUE.mix(0.7).filled(),
                )
            }))
            .map_err(|e| fail(e.to_string()))?;
    }
    root.present().map_err(|e| fail(e.to_string()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rt::stats::fixed_histogram;

    #[test]
    fn log_bins_group_by_twentieth_of_a_decade() {
        let mut h = fixed_histogram(1_000_000_000).unwrap();
        h.record_n(23_000, 10).unwrap();
        h.record_n(24_000, 5).unwrap();
        h.record_n(2_000_000, 1).unwrap();
        let bins = log_bins(&h);
        assert_eq!(bins.len(), 2, "{bins:?}");
        assert_eq!(bins[0].2, 15);
        assert!(bins[0].0 <= 23.0 && bins[0].1 > 24.0);
        assert_eq!(bins[1].2, 1);
    }

    #[test]
    fn writes_an_svg_file() {
        let mut h = fixed_histogram(1_000_000_000).unwrap();
        h.record_n(30_000, 100).unwrap();
        h.record_n(400_000, 3).unwrap();
        let empty = fixed_histogram(1_000_000_000).unwrap();
        let path =
            std::env::temp_dir().join(format!("rollplant-svg-test-{}.svg", std::process::id()));
        write_svg_histograms(&path, &[("lateness", &h), ("empty", &empty)]).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert!(
            text.starts_with("<svg") && text.contains("lateness (103 samples)"),
            "{}",
            &text[..200.min(text.len())]
        );
        assert!(text.contains("<rect"));
    }
}
