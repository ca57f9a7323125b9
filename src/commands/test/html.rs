//! `--report DIR`: `index.html` with a table of the cases, their verdicts and each metric against
//! its limit, and per case an SVG plot (roll, wheel loads, steering, bar torque over time, the
//! fault windows shaded, the limits drawn) and the candump log of the bus.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;

use crate::campaign::{CampaignReport, CaseResult};
use crate::commands::recorder::CandumpFile;
use crate::model::WHEEL_NAMES;
use crate::report::{Panel, Series, plot_panels};

/// Writes the report into `dir` (created if missing).
pub fn write_report(report: &CampaignReport, dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    for case in &report.cases {
        let stem = file_stem(&case.name);
        if let Some(run) = &case.run {
            plot_panels(&dir.join(format!("{stem}.svg")), &panels(case))?;
            let mut w = CandumpFile::create(&dir.join(format!("{stem}.log")), "vcan0", 0)?;
            for (t, f) in &run.frames {
                w.write(*t, *f, None)?;
            }
            w.finish()?;
        }
    }
    let path = dir.join("index.html");
    std::fs::write(&path, index(report)).with_context(|| format!("cannot write {}", path.display()))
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
}

fn index(report: &CampaignReport) -> String {
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <title>rollplant test {suite}</title>\n<style>\
         body{{font-family:sans-serif;margin:2em}} table{{border-collapse:collapse;margin-bottom:1em}} \
         td,th{{border:1px solid #ccc;padding:4px 8px;text-align:left}} \
         .pass{{background:#d8f5d8}} .fail{{background:#f8d0d0}} img{{max-width:100%}}\
         </style></head><body>\n<h1>rollplant test: {suite}</h1>\n\
         <p>{file} &mdash; ECU under test: {ecu} &mdash; {mode}</p>\n\
         <p id=\"totals\"><b>{passed} passed, {failed} failed</b>; {sim:.1} s simulated in {wall:.2} s.</p>\n\
         <table id=\"cases\"><tr><th>case</th><th>verdict</th><th>faults injected</th><th>metric</th>\
         <th>measured</th><th>limit</th></tr>\n",
        suite = escape(&report.suite),
        file = escape(&report.file),
        ecu = escape(&report.ecu),
        mode = escape(&report.mode),
        passed = report.passed,
        failed = report.failed,
        sim = report.simulated_s,
        wall = report.wall_s,
    );
    for c in &report.cases {
        let rows = c.checks.len().max(1);
        let verdict = if c.passed { "pass" } else { "fail" };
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
            "<tr class=\"{verdict}\"><td rowspan=\"{rows}\"><a href=\"#{stem}\">{name}</a></td>\
             <td rowspan=\"{rows}\">{v}{why}</td><td rowspan=\"{rows}\">{faults}</td>",
            stem = file_stem(&c.name),
            name = escape(&c.name),
            v = verdict.to_uppercase(),
            why = c
                .incomplete
                .as_ref()
                .map(|w| format!("<br>incomplete: {}", escape(w)))
                .unwrap_or_default(),
            faults = escape(&faults).replace("&lt;br&gt;", "<br>"),
        );
        if c.checks.is_empty() {
            h += "<td colspan=\"3\">no expectation</td></tr>\n";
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
    for c in &report.cases {
        let stem = file_stem(&c.name);
        let _ = writeln!(
            h,
            "<h2 id=\"{stem}\">{} &mdash; {}</h2>\n<p><a href=\"{stem}.log\">candump log</a></p>\n\
             <img src=\"{stem}.svg\" alt=\"{} over time\">",
            escape(&c.name),
            if c.passed { "PASS" } else { "FAIL" },
            escape(&c.name)
        );
    }
    h += "</body></html>\n";
    h
}

/// Roll, wheel loads, road-wheel angle and bar torque over time, fault windows shaded, the
/// limits of the case's roll and wheel-load expectations drawn.
fn panels(case: &CaseResult) -> Vec<Panel> {
    let Some(run) = &case.run else {
        return Vec::new();
    };
    let s = &run.record.samples;
    let thin = || s.iter().step_by(5);
    let line = |label: &str, f: &dyn Fn(&crate::sim::Sample) -> f64| Series {
        label: label.into(),
        points: thin().map(|x| (x.time, f(x))).collect(),
    };
    let bands: Vec<(f64, f64)> = case.faults.iter().map(|f| (f.from_s, f.to_s)).collect();
    let limits = |metric: &str, scale: f64| -> Vec<(String, f64)> {
        case.checks
            .iter()
            .filter(|k| k.metric == metric)
            .filter_map(|k| {
                let bound: f64 = k.limit.rsplit(' ').next()?.parse().ok()?;
                Some((format!("{metric} {}", k.limit), bound * scale))
            })
            .collect()
    };
    let mut roll_limits = limits("max_roll_deg", 1.0);
    roll_limits.extend(
        limits("max_roll_deg", -1.0)
            .into_iter()
            .map(|(l, y)| (format!("-({l})"), y)),
    );
    vec![
        Panel {
            title: format!("{}: roll angle", case.name),
            x_label: "time (s)".into(),
            y_label: "roll (deg)".into(),
            series: vec![line("roll", &|x| x.out.roll.to_degrees())],
            bands: bands.clone(),
            limits: roll_limits,
        },
        Panel {
            title: "Vertical wheel loads".into(),
            x_label: "time (s)".into(),
            y_label: "load (N)".into(),
            series: (0..4)
                .map(|k| line(WHEEL_NAMES[k], &|x| x.out.wheel_load[k]))
                .collect(),
            bands: bands.clone(),
            limits: limits("min_wheel_load_n", 1.0),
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
            limits: limits("max_bar_torque_nm", 1.0),
        },
    ]
}
