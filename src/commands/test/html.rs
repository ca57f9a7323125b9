//! `--report DIR`: `index.html` with a table of the cases, their verdicts and each metric against
//! its limit, and per case an SVG plot (roll, wheel loads, steering, bar torque over time, the
//! fault windows shaded, the limits drawn, a check's window as the stretch of time its limit
//! covers) and the candump log of the bus; the index links every file of the report, those the
//! campaign wrote into `DIR` too (the in-process plant's CSV and candump log per case, the ECU
//! process's output and the DBC it was given).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;

use crate::campaign::metrics::Value;
use crate::campaign::vary::{Setting, VariedSummary};
use crate::campaign::{CampaignReport, CaseResult, Check};
use crate::commands::recorder::CandumpFile;
use crate::model::WHEEL_NAMES;
use crate::report::{
    Histogram, Limit, Panel, Point, Scatter, Series, plot_histograms, plot_panels, plot_scatters,
};

/// The files a campaign wrote besides the report's own (which [`write_report`] adds), each with
/// what it is: the index links those that exist.
#[derive(Debug, Clone, Default)]
pub struct Written {
    /// The campaign's: `("what the ECU process printed", DIR/ecu-output.txt)`.
    pub campaign: Vec<(String, PathBuf)>,
    /// A case's, by case name: `("fig5-75-active", "the plant's state every tick (CSV)", DIR/fig5-75-active.plant.csv)`.
    pub cases: Vec<(String, String, PathBuf)>,
}

/// Writes the report into `dir` (created if missing): a plot and the bus's candump log per case
/// (its lines naming the bus the case ran on), and `index.html` linking them and the files of
/// `written`.
pub fn write_report(report: &CampaignReport, dir: &Path, written: &Written) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut files = Written {
        campaign: written.campaign.clone(),
        cases: Vec::new(),
    };
    for case in &report.cases {
        let stem = file_stem(&case.name);
        if let Some(run) = &case.run {
            let plot = dir.join(format!("{stem}.svg"));
            plot_panels(&plot, &panels(case))?;
            files
                .cases
                .push((case.name.clone(), "the plot (SVG)".into(), plot));
            let log = dir.join(format!("{stem}.log"));
            let mut w = CandumpFile::create(&log, &run.bus, 0)?;
            for (t, f) in &run.frames {
                w.write(*t, *f, None)?;
            }
            w.finish()?;
            files.cases.push((
                case.name.clone(),
                format!("the case's frames on the bus {} (candump log)", run.bus),
                log,
            ));
        }
    }
    for v in &report.varied {
        files.cases.extend(write_varied_plots(report, v, dir)?);
    }
    files.cases.extend(written.cases.iter().cloned());
    let path = dir.join("index.html");
    std::fs::write(&path, index(report, dir, &files))
        .with_context(|| format!("cannot write {}", path.display()))
}

/// `path` as a link from `dir`'s index (`/`-separated, relative), if it is a file below `dir`.
fn link_from(dir: &Path, path: &Path) -> Option<String> {
    if !path.is_file() {
        return None;
    }
    let (dir, path) = (dir.canonicalize().ok()?, path.canonicalize().ok()?);
    let rel = path.strip_prefix(&dir).ok()?;
    let parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_str().map(percent_escape))
        .collect::<Option<_>>()?;
    Some(parts.join("/"))
}

/// A path segment for an `href`: characters that would end or change the link escaped.
fn percent_escape(segment: &str) -> String {
    let mut out = String::new();
    for b in segment.bytes() {
        if b.is_ascii_alphanumeric() || b"-_.~".contains(&b) {
            out.push(b as char);
        } else {
            let _ = write!(out, "%{b:02X}");
        }
    }
    out
}

/// A list of files: each linked when it is a file below `dir`, named with its path when it is
/// elsewhere, left out when it was not written.
fn file_list(id: &str, dir: &Path, files: &[(&str, &Path)]) -> String {
    let mut items = String::new();
    for (what, path) in files {
        match link_from(dir, path) {
            Some(href) => {
                let name = path.file_name().unwrap_or_default().to_string_lossy();
                let _ = writeln!(
                    items,
                    "<li><a href=\"{href}\">{}</a> &mdash; {}</li>",
                    escape(&name),
                    escape(what)
                );
            }
            None if path.is_file() => {
                let _ = writeln!(
                    items,
                    "<li>{}: <code>{}</code> (outside the report's directory)</li>",
                    escape(what),
                    escape(&path.display().to_string())
                );
            }
            None => {}
        }
    }
    if items.is_empty() {
        return String::new();
    }
    format!("<ul class=\"files\" id=\"{id}\">\n{items}</ul>\n")
}

/// A file name for a case: its name with anything but letters, digits, `-` and `_` as `_`.
pub fn file_stem(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// One row per varied case: its pass rate and worst variant (the variants are rows of the
/// cases' table below).
fn varied_table(report: &CampaignReport) -> String {
    if report.varied.is_empty() {
        return String::new();
    }
    let mut h = "<table id=\"varied\"><tr><th>varied case</th><th>keys</th><th>passed</th>\
                 <th>pass rate</th><th>worst variant</th><th>its values</th><th>its tightest \
                 check</th></tr>\n"
        .to_owned();
    for v in &report.varied {
        let cls = if v.passed == v.variants {
            "pass"
        } else {
            "fail"
        };
        let (worst, values, check) = match &v.worst {
            // A variant that passed has no section of its own (see `has_section`).
            Some(w) => (
                if w.passed {
                    escape(&w.name)
                } else {
                    format!(
                        "<a href=\"#{}\">{}</a>",
                        file_stem(&w.name),
                        escape(&w.name)
                    )
                },
                escape(
                    &w.values
                        .iter()
                        .map(|(k, x)| format!("{k}={x}"))
                        .collect::<Vec<_>>()
                        .join(", "),
                ),
                escape(&w.check),
            ),
            None => Default::default(),
        };
        let _ = writeln!(
            h,
            "<tr class=\"{cls}\"><td><a href=\"#varied-{}\">{}</a></td><td>{}</td><td>{} of {}</td>\
             <td>{:.1} %</td><td>{worst}</td><td>{values}</td><td>{check}</td></tr>",
            file_stem(&v.case),
            escape(&v.case),
            escape(&v.keys.join(", ")),
            v.passed,
            v.variants,
            v.pass_rate * 100.0
        );
    }
    h += "</table>\n";
    h
}

/// The variants of the varied case `v` that ran.
fn variants_of<'a>(report: &'a CampaignReport, v: &VariedSummary) -> Vec<&'a CaseResult> {
    report
        .cases
        .iter()
        .filter(|c| c.not_run.is_none() && c.variant.as_ref().is_some_and(|x| x.of == v.case))
        .collect()
}

/// `c`'s value of `metric` (the first check of it), if it measured a finite number.
fn measured(c: &CaseResult, metric: &str) -> Option<f64> {
    match c.checks.iter().find(|k| k.metric == metric)?.measured {
        Some(Value::Number(x)) if x.is_finite() => Some(x),
        _ => None,
    }
}

/// The bounds every variant holds `metric` to alike (the absolute ones; a relative bound is a
/// number of its own per variant), as (label, value).
fn common_bounds(variants: &[&CaseResult], metric: &str) -> Vec<(String, f64)> {
    let Some(first) = variants.first() else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for k in first
        .checks
        .iter()
        .filter(|k| k.metric == metric && k.against.is_none())
    {
        for bound in [k.min, k.max].into_iter().flatten() {
            let alike = variants.iter().all(|c| {
                c.checks
                    .iter()
                    .any(|o| o.metric == metric && o.against.is_none() && o.limit == k.limit)
            });
            if alike {
                out.push((format!("limit {}", k.limit), bound));
            }
        }
    }
    out
}

/// The metrics plotted against the varied keys: the worst variant's (the tightest check's)
/// first, then the others the variants measured.
fn plotted_metrics(v: &VariedSummary) -> Vec<&str> {
    let mut out: Vec<&str> = Vec::new();
    if let Some(w) = &v.worst
        && v.spreads.iter().any(|s| s.metric == w.metric)
    {
        out.push(&w.metric);
    }
    for s in &v.spreads {
        if !out.contains(&s.metric.as_str()) {
            out.push(&s.metric);
        }
    }
    out
}

/// The varied case `v`'s plots into `dir`: each metric's histogram over the variants (one
/// file), and each metric against every varied key (a file per metric), the failing variants
/// marked; as (varied case, what, path) for the index.
fn write_varied_plots(
    report: &CampaignReport,
    v: &VariedSummary,
    dir: &Path,
) -> anyhow::Result<Vec<(String, String, PathBuf)>> {
    let variants = variants_of(report, v);
    let stem = file_stem(&v.case);
    let mut out = Vec::new();
    let histograms: Vec<Histogram> = v
        .spreads
        .iter()
        .map(|s| Histogram {
            title: format!("{} over {} variants", s.metric, s.measured),
            x_label: s.metric.clone(),
            values: variants
                .iter()
                .filter_map(|c| measured(c, &s.metric).map(|x| (x, !c.passed)))
                .collect(),
            limits: common_bounds(&variants, &s.metric),
        })
        .collect();
    if !histograms.is_empty() {
        let path = dir.join(format!("{stem}.spread.svg"));
        plot_histograms(&path, &histograms)?;
        out.push((
            v.case.clone(),
            "each metric's distribution over the variants (SVG)".into(),
            path,
        ));
    }
    for metric in plotted_metrics(v) {
        let bounds = common_bounds(&variants, metric);
        let charts: Vec<Scatter> = v
            .keys
            .iter()
            .enumerate()
            .map(|(j, key)| {
                let mut names: Vec<String> = Vec::new();
                let points = variants
                    .iter()
                    .filter_map(|c| {
                        let y = measured(c, metric)?;
                        let (_, setting) = c.variant.as_ref()?.values.get(j)?;
                        let x = match setting {
                            Setting::Number(x) => *x,
                            Setting::Text(t) => match names.iter().position(|n| n == t) {
                                Some(k) => k as f64,
                                None => {
                                    names.push(t.clone());
                                    (names.len() - 1) as f64
                                }
                            },
                        };
                        Some(Point {
                            x,
                            y,
                            failed: !c.passed,
                            label: format!(
                                "{}: {metric} = {y:.4}{}",
                                c.name,
                                if c.passed { "" } else { " (failed)" }
                            ),
                        })
                    })
                    .collect();
                Scatter {
                    title: format!("{metric} against {key}"),
                    x_label: key.clone(),
                    y_label: metric.to_owned(),
                    points,
                    x_names: names,
                    limits: bounds.clone(),
                }
            })
            .collect();
        let path = dir.join(format!("{stem}.{}.svg", file_stem(metric)));
        plot_scatters(&path, &charts)?;
        out.push((
            v.case.clone(),
            format!("{metric} against each varied key, the failing variants marked (SVG)"),
            path,
        ));
    }
    Ok(out)
}

/// A section per varied case: each metric's distribution (a table and its histograms) and the
/// plots of the metrics against the varied keys, with the files they are in.
fn varied_sections(report: &CampaignReport, dir: &Path, files: &Written) -> String {
    let mut h = String::new();
    for v in &report.varied {
        let stem = file_stem(&v.case);
        let _ = writeln!(
            h,
            "<h2 id=\"varied-{stem}\">{}: {} of {} variants passed ({:.1} %)</h2>",
            escape(&v.case),
            v.passed,
            v.variants,
            v.pass_rate * 100.0
        );
        if !v.spreads.is_empty() {
            let _ = writeln!(
                h,
                "<table class=\"spread\" id=\"spread-{stem}\"><tr><th>metric</th><th>variants \
                 measured</th><th>failed a check of it</th><th>min</th><th>5 %</th><th>median</th>\
                 <th>95 %</th><th>max</th><th>mean</th></tr>"
            );
            for s in &v.spreads {
                let cls = if s.failed == 0 { "pass" } else { "fail" };
                let _ = writeln!(
                    h,
                    "<tr class=\"{cls}\"><td>{}</td><td>{}</td><td>{}</td><td>{:.4}</td><td>{:.4}</td>\
                     <td>{:.4}</td><td>{:.4}</td><td>{:.4}</td><td>{:.4}</td></tr>",
                    escape(&s.metric),
                    s.measured,
                    s.failed,
                    s.min,
                    s.p5,
                    s.median,
                    s.p95,
                    s.max,
                    s.mean
                );
            }
            h += "</table>\n";
        }
        let own: Vec<(&str, &Path)> = files
            .cases
            .iter()
            .filter(|(case, _, _)| *case == v.case)
            .map(|(_, what, path)| (what.as_str(), path.as_path()))
            .collect();
        h += &file_list(&format!("varied-{stem}-files"), dir, &own);
        for (what, path) in &own {
            if let Some(src) = link_from(dir, path) {
                let _ = writeln!(h, "<img src=\"{src}\" alt=\"{}\">", escape(what));
            }
        }
    }
    h
}

/// Whether `c` has a section of its own below the table: every case but a variant that
/// passed (its trace was not kept: see [`crate::campaign::run_cases`]).
fn has_section(c: &CaseResult) -> bool {
    c.variant.is_none() || !c.passed
}

fn index(report: &CampaignReport, dir: &Path, files: &Written) -> String {
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <title>rollplant test {suite}</title>\n<style>\
         body{{font-family:sans-serif;margin:2em}} table{{border-collapse:collapse;margin-bottom:1em}} \
         td,th{{border:1px solid #ccc;padding:4px 8px;text-align:left}} \
         .pass{{background:#d8f5d8}} .fail{{background:#f8d0d0}} .notrun{{background:#eee}} img{{max-width:100%}}\
         </style></head><body>\n<h1>rollplant test: {suite}</h1>\n\
         <p>{file} &mdash; ECU under test: {ecu} &mdash; {mode}</p>\n\
         <p id=\"totals\"><b>{passed} passed, {failed} failed{not_run}</b>; {sim:.1} s simulated in {wall:.2} s.</p>\n\
         {varied}{sections}<table id=\"cases\"><tr><th>case</th><th>verdict</th><th>faults injected</th><th>metric</th>\
         <th>measured</th><th>limit</th></tr>\n",
        suite = escape(&report.suite),
        file = escape(&report.file),
        ecu = escape(&report.ecu),
        mode = escape(&report.mode),
        passed = report.passed,
        failed = report.failed,
        not_run = match report.not_run {
            0 => String::new(),
            n => format!(", {n} not run"),
        },
        sim = report.simulated_s,
        wall = report.wall_s,
        varied = varied_table(report),
        sections = varied_sections(report, dir, files),
    );
    for c in &report.cases {
        let rows = c.checks.len().max(1);
        let verdict = match (c.passed, &c.not_run) {
            (true, _) => "pass",
            (false, Some(_)) => "notrun",
            (false, None) => "fail",
        };
        let faults = c
            .faults
            .iter()
            .map(|f| {
                format!(
                    "{} {} [{}, {}] s",
                    f.kind,
                    f.message.clone().or(f.signal.clone()).unwrap_or_default(),
                    f.from_s,
                    f.to_s
                )
            })
            .collect::<Vec<_>>()
            .join("<br>");
        let _ = write!(
            h,
            "<tr class=\"{verdict}\"><td rowspan=\"{rows}\">{name}</td>\
             <td rowspan=\"{rows}\">{v}{why}</td><td rowspan=\"{rows}\">{faults}</td>",
            name = if has_section(c) {
                format!(
                    "<a href=\"#{}\">{}</a>",
                    file_stem(&c.name),
                    escape(&c.name)
                )
            } else {
                escape(&c.name)
            },
            v = if c.not_run.is_some() {
                "NOT RUN".into()
            } else {
                verdict.to_uppercase()
            },
            why = c
                .incomplete
                .as_ref()
                .map(|w| format!("<br>incomplete: {}", escape(w)))
                .or(c.not_run.as_ref().map(|w| format!("<br>{}", escape(w))))
                .unwrap_or_default(),
            faults = escape(&faults).replace("&lt;br&gt;", "<br>"),
        );
        if c.checks.is_empty() {
            h += if c.not_run.is_some() {
                "<td colspan=\"3\">not run</td></tr>\n"
            } else {
                "<td colspan=\"3\">no expectation</td></tr>\n"
            };
        }
        for (k, check) in c.checks.iter().enumerate() {
            if k > 0 {
                let _ = write!(h, "<tr class=\"{verdict}\">");
            }
            let cls = if check.passed { "pass" } else { "fail" };
            let _ = writeln!(
                h,
                "<td class=\"{cls}\">{}</td><td class=\"{cls}\">{}</td><td class=\"{cls}\">{}</td></tr>",
                escape(&check.metric),
                match (&check.measured, &check.not_measured) {
                    (Some(v), _) => escape(&v.to_string()),
                    (None, Some(why)) => format!("not measured: {}", escape(why)),
                    (None, None) => "not measured".into(),
                },
                escape(&check.limit)
            );
        }
    }
    h += "</table>\n";
    let campaign: Vec<(&str, &Path)> = files
        .campaign
        .iter()
        .map(|(what, path)| (what.as_str(), path.as_path()))
        .collect();
    let list = file_list("campaign-files", dir, &campaign);
    if !list.is_empty() {
        h += "<h2>Files of the campaign</h2>\n";
        h += &list;
    }
    if let Some(out) = report.ecu_output.as_ref().filter(|o| !o.is_empty()) {
        let _ = writeln!(
            h,
            "<details id=\"ecu-output\"><summary>What the ECU process printed (the end of its \
             output)</summary><pre>{}</pre></details>",
            escape(out)
        );
    }
    for c in report.cases.iter().filter(|c| has_section(c)) {
        let stem = file_stem(&c.name);
        let _ = writeln!(
            h,
            "<h2 id=\"{stem}\">{} &mdash; {}</h2>",
            escape(&c.name),
            if c.passed { "PASS" } else { "FAIL" },
        );
        let own: Vec<(&str, &Path)> = files
            .cases
            .iter()
            .filter(|(case, _, _)| *case == c.name)
            .map(|(_, what, path)| (what.as_str(), path.as_path()))
            .collect();
        h += &file_list(&format!("{stem}-files"), dir, &own);
        let plot = dir.join(format!("{stem}.svg"));
        if let Some(src) = own
            .iter()
            .find(|(_, p)| *p == plot.as_path())
            .and_then(|(_, p)| link_from(dir, p))
        {
            let _ = writeln!(
                h,
                "<img src=\"{src}\" alt=\"{} over time\">",
                escape(&c.name)
            );
        }
    }
    h += "</body></html>\n";
    h
}

/// Roll, wheel loads, road-wheel angle and bar torque over time, fault windows shaded, the
/// numeric limits of the case's expectations on those quantities drawn (over the window of each
/// check that has one; both signs for a metric of magnitudes, as the max roll).
fn panels(case: &CaseResult) -> Vec<Panel> {
    let Some(run) = &case.run else {
        return Vec::new();
    };
    let s = &run.record.samples;
    let thin = || s.iter().step_by(5);
    let line = |label: &str, f: &dyn Fn(&crate::sim::Sample) -> f64| Series {
        label: label.into(),
        points: thin().map(|x| (x.time, f(x))).collect(),
        ..Default::default()
    };
    let bands: Vec<(f64, f64)> = case.faults.iter().map(|f| (f.from_s, f.to_s)).collect();
    let limits = |metric: &str, both_signs: bool| -> Vec<Limit> {
        let mut drawn: Vec<Limit> = case
            .checks
            .iter()
            .filter(|k| k.name == metric && k.against.is_none())
            .flat_map(limits_of)
            .collect();
        if both_signs {
            let mirrored: Vec<Limit> = drawn
                .iter()
                .map(|l| Limit {
                    label: format!("-({})", l.label),
                    y: -l.y,
                    window: l.window,
                })
                .collect();
            drawn.extend(mirrored);
        }
        drawn
    };
    vec![
        Panel {
            title: format!("{}: roll angle", case.name),
            x_label: "time (s)".into(),
            y_label: "roll (deg)".into(),
            series: vec![line("roll", &|x| x.out.roll.to_degrees())],
            bands: bands.clone(),
            limits: limits("max_roll_deg", true),
        },
        Panel {
            title: "Vertical wheel loads".into(),
            x_label: "time (s)".into(),
            y_label: "load (N)".into(),
            series: (0..4)
                .map(|k| line(WHEEL_NAMES[k], &|x| x.out.wheel_load[k]))
                .collect(),
            bands: bands.clone(),
            limits: limits("min_wheel_load_n", false),
        },
        Panel {
            title: "Road-wheel angle".into(),
            x_label: "time (s)".into(),
            y_label: "angle (deg)".into(),
            series: vec![line("road-wheel angle", &|x| {
                x.out.road_wheel_angle.to_degrees()
            })],
            bands: bands.clone(),
            limits: Vec::new(),
        },
        Panel {
            title: "Bar torque delivered".into(),
            x_label: "time (s)".into(),
            y_label: "torque (N m)".into(),
            series: vec![
                line("front", &|x| x.out.bar_torque[0]),
                line("rear", &|x| x.out.bar_torque[1]),
            ],
            bands,
            limits: limits("max_bar_torque_nm", true),
        },
    ]
}

/// The lines of a check's numeric bounds, over its window if it has one: `max_bar_torque_nm
/// [1.08, 1.2] s <= 300` is a line at 300 from 1.08 s to 1.2 s.
fn limits_of(check: &Check) -> Vec<Limit> {
    let window = check.window_s.map(|[a, b]| (a, b));
    // One bound: its text says it all (`<= 70 % of fig5-75-passive (8.41) = 5.89`).
    let one = check.min.is_none() || check.max.is_none();
    let mut lines = Vec::new();
    let mut line = |op: &str, y: Option<f64>| {
        if let Some(y) = y.filter(|y| y.is_finite()) {
            let label = if one {
                format!("{} {}", check.metric, check.limit)
            } else {
                format!("{} {op} {}", check.metric, Value::Number(y))
            };
            lines.push(Limit { label, y, window });
        }
    };
    line(">=", check.min);
    line("<=", check.max);
    lines
}
