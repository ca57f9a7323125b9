//! `rollplant road`: road files, checked section by section; an ISO 8608 section's generated
//! profile measured against its class.

use crate::config::{Road, load_road};
use crate::report::{Dash, Panel, Series, plot_panels};
use crate::road::iso8608;
use crate::road::psd;
use clap::Subcommand;
use std::fmt::Write;
use std::path::PathBuf;

/// The `rollplant road` commands.
#[derive(Subcommand)]
pub enum RoadCommand {
    /// Load a road file and print each section: where it lies along the path, its surface,
    /// the heights and friction of the left and right tracks, and for an ISO 8608 section the
    /// class its generated profile measures (the displacement PSD fitted over the band).
    Check {
        /// The road (TOML, e.g. hil-config/roads/iso-c.toml, or a measured CSV).
        road: String,
        /// Also draw the profile of both tracks and, for each ISO 8608 section, its measured
        /// PSD against the class line and the class's band (.svg or .png).
        #[arg(long, value_name = "FILE")]
        plot: Option<PathBuf>,
    },
}

/// `rollplant road check`.
pub(super) fn command(c: RoadCommand) -> anyhow::Result<()> {
    match c {
        RoadCommand::Check { road, plot } => {
            let (text, panels) = report(&load_road(&road)?)?;
            print!("{text}");
            if let Some(path) = plot {
                if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                    std::fs::create_dir_all(dir)
                        .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", dir.display()))?;
                }
                plot_panels(&path, &panels)?;
                println!("plot: {}", path.display());
            }
        }
    }
    Ok(())
}

/// The check's text, and its plots: the profile, then each ISO 8608 section's PSD.
fn report(road: &Road) -> anyhow::Result<(String, Vec<Panel>)> {
    let t = &road.table;
    let samples = t.length_m() / t.step_m();
    let every = (samples / 4000.0).ceil().max(1.0) as usize;
    let profile = |side: usize| Series {
        label: ["left track", "right track"][side].into(),
        points: (0..=samples.round() as usize)
            .step_by(every)
            .map(|i| (i as f64 * t.step_m(), t.sample(i)[side] * 1e3))
            .collect(),
        dash: Dash::nth(side),
    };
    let mut panels = vec![Panel {
        title: format!("{}: road profile", road.file),
        x_label: "distance along the path (m)".into(),
        y_label: "height (mm)".into(),
        series: vec![profile(0), profile(1)],
        ..Default::default()
    }];
    let mut out = String::new();
    writeln!(
        out,
        "{}: {}\n{:.2} m in {} sections, sampled every {} m; past the end the road goes on flat",
        road.file,
        road.spec.description,
        t.length_m(),
        road.sections.len(),
        t.step_m()
    )?;
    for (k, (section, built)) in road.spec.sections.iter().zip(&road.sections).enumerate() {
        let (from, to) = built.span_m;
        let (i0, i1) = (
            (from / t.step_m()).round() as usize,
            (to / t.step_m()).round() as usize,
        );
        let track = |side: usize| -> Vec<f64> { (i0..=i1).map(|i| t.sample(i)[side]).collect() };
        let (left, right) = (track(0), track(1));
        let range = |v: &[f64]| {
            let (lo, hi) = v
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                    (a.min(x), b.max(x))
                });
            format!("[{:+.4}, {:+.4}] m", lo, hi)
        };
        let mu = |side: usize| {
            let v: Vec<f64> = (i0..i1.max(i0 + 1))
                .map(|i| t.sample(i)[2 + side])
                .collect();
            let (lo, hi) = v
                .iter()
                .fold((f64::INFINITY, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
            if lo == hi {
                format!("{lo:.2}")
            } else {
                format!("{lo:.2}-{hi:.2}")
            }
        };
        writeln!(
            out,
            "section {:<2} {:<9} {:>9.2} - {:>9.2} m   left z {}, right z {}   mu left {}, right {}",
            k + 1,
            section.surface,
            from,
            to,
            range(&left),
            range(&right),
            mu(0),
            mu(1)
        )?;
        if let Some(iso) = &built.iso8608 {
            let (band, waviness, target) = (iso.band, iso.waviness, iso.gd_n0);
            // Segments long enough for four wavelengths of the band's lowest frequency, or
            // half the section.
            let want = (4.0 / (band.0 * t.step_m())).ceil() as usize;
            let segment = want.min(left.len() / 2).max(8);
            let fit_from = band.0.max(2.0 / (segment as f64 * t.step_m()));
            let mut measured = Vec::new();
            let log = |n: f64, g: f64| (n.log10(), g.log10());
            let line = |label: String, gd0: f64, dash: Dash| Series {
                label,
                points: [band.0, band.1]
                    .map(|n| log(n, gd0 * (n / iso8608::N0).powf(-waviness)))
                    .to_vec(),
                dash,
            };
            let class = iso8608::class_of(target).map_or("?".into(), |c| c.to_string());
            let mut psd_panel = Panel {
                title: format!("section {}: displacement PSD (log10)", k + 1),
                x_label: "log10 n (cycle/m)".into(),
                y_label: "log10 Gd (m^3)".into(),
                series: vec![
                    line(format!("class {class} line"), target, Dash::Solid),
                    line(
                        format!("class {class} lower bound"),
                        target / 2.0,
                        Dash::Dotted,
                    ),
                    line(
                        format!("class {class} upper bound"),
                        target * 2.0,
                        Dash::Dotted,
                    ),
                ],
                ..Default::default()
            };
            for (name, z) in [("left", &left), ("right", &right)] {
                let spectrum = psd::welch(z, t.step_m(), segment)?;
                psd_panel.series.push(Series {
                    label: format!("{name} track, measured"),
                    points: spectrum
                        .n
                        .iter()
                        .zip(&spectrum.gd)
                        .filter(|&(&n, &g)| n >= fit_from && n <= band.1 && g > 0.0)
                        .map(|(&n, &g)| log(n, g))
                        .collect(),
                    dash: Dash::Dashed,
                });
                let gd = psd::fit_gd_n0(&spectrum, (fit_from, band.1), waviness)?;
                let class = iso8608::class_of(gd).map_or("?".into(), |c| c.to_string());
                let rms = (z.iter().map(|v| v * v).sum::<f64>() / z.len() as f64).sqrt();
                measured.push(format!(
                    "{name} Gd(n0) {:.1}e-6 m^3 (class {class}), RMS {:.1} mm",
                    gd * 1e6,
                    rms * 1e3
                ));
            }
            writeln!(
                out,
                "           target Gd(n0) {:.1}e-6 m^3 (class {}), w {waviness}; measured over \
                 {:.3}-{:.2} cycle/m: {}",
                target * 1e6,
                class,
                fit_from,
                band.1,
                measured.join("; ")
            )?;
            panels.push(psd_panel);
        }
    }
    Ok((out, panels))
}
