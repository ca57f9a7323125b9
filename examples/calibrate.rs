//! Fits the paper's eight figures (four roll maxima, four minimum wheel loads) by Nelder-Mead
//! over the calibrated parameters: front and rear spring rate, the bar's motion ratio, and the
//! amplitude of the reconstructed Figure 5 ramp. Prints the fit; it writes nothing.
//!
//! `cargo run --release --example calibrate`
//!
//! `cargo run --release --example calibrate -- refit` tries the re-fit of the paper
//! reading: the same five values, the springs bounded to 15-60 kN/m per wheel (ride frequencies
//! of about 0.8-1.7 Hz), each residual weighted by its target (0.1 deg, 5 %) and the largest
//! one minimised (a p = 8 norm); it prints whether every residual met its target.
//!
//! `cargo run --release --example calibrate -- physical` fits the one calibrated value of
//! `hil-config/vehicle-physical.toml`, the bar's motion ratio, to the paper's two roll maxima
//! with the bar (6.5 and 8.2 deg), with its sourced springs and the shipped paper-fig5 rule.

use rollplant::maneuver::SteeringRule;
use rollplant::model::{BarMode, Vehicle, VehicleParams};
use rollplant::sim::{SimSettings, Summary, simulate};

/// (speed km/h, bar, paper max roll deg, paper min wheel load N)
const PAPER: [(f64, BarMode, f64, f64); 4] = [
    (60.0, BarMode::None, 7.1, 1385.0),
    (60.0, BarMode::Passive, 6.5, 2068.0),
    (75.0, BarMode::None, 9.0, 485.0),
    (75.0, BarMode::Passive, 8.2, 1162.0),
];

fn cases(x: &[f64]) -> Vec<Summary> {
    let mut p = VehicleParams::paper();
    p.front.spring_npm = x[0] * 1e3;
    p.rear.spring_npm = x[1] * 1e3;
    p.stabilizer_bar.motion_ratio = x[2];
    let rule = SteeringRule::parse(
        "fit",
        &format!(
            "time_s,road_wheel_angle_deg\n0,0\n0.5,0\n{},{}\n",
            0.5 + x[4],
            x[3]
        ),
    )
    .unwrap();
    let v = Vehicle::new(p);
    PAPER
        .iter()
        .map(|&(kmh, bar, _, _)| {
            let s = SimSettings {
                speed: kmh / 3.6,
                bar_mode: bar,
                hold_speed: std::env::var_os("COAST").is_none(),
                dt: 1e-3,
                duration: 8.0,
            };
            Summary::of(&simulate(&v, &rule, &s).unwrap().0)
        })
        .collect()
}

fn cost(x: &[f64]) -> f64 {
    if x[0] <= 5.0
        || x[1] <= 5.0
        || x[2] <= 0.05
        || x[2] > 1.0
        || x[3] <= 0.5
        || x[4] < 0.05
        || x[4] > 4.0
    {
        return 1e9;
    }
    cases(x)
        .iter()
        .zip(PAPER)
        .map(|(s, (_, _, roll, load))| {
            // Roll is held inside 0.2 deg (the tolerance is 0.3); the loads are fitted in per cent.
            let roll_err = (s.max_roll_deg - roll).abs();
            let over = (roll_err - 0.2).max(0.0) / 0.01;
            (roll_err / 0.1).powi(2)
                + over * over
                + ((s.min_wheel_load.load_n / load - 1.0) / 0.05).powi(2)
        })
        .sum()
}

/// Max roll (deg) of the two passive-bar cases of the physical vehicle at motion ratio `mr`.
fn physical_rolls(mr: f64) -> Vec<(f64, f64, Summary)> {
    let mut p = VehicleParams::physical();
    p.stabilizer_bar.motion_ratio = mr;
    let v = Vehicle::new(p);
    let rule = rollplant::maneuver::named("paper-fig5").unwrap();
    PAPER
        .iter()
        .filter(|c| c.1 == BarMode::Passive)
        .map(|&(kmh, bar, roll, _)| {
            let s = SimSettings {
                speed: kmh / 3.6,
                bar_mode: bar,
                hold_speed: true,
                dt: 1e-3,
                duration: 8.0,
            };
            (kmh, roll, Summary::of(&simulate(&v, &rule, &s).unwrap().0))
        })
        .collect()
}

/// Golden-section search of the motion ratio in [0.2, 1] for the least squared roll error.
fn fit_physical() {
    let cost = |mr: f64| {
        physical_rolls(mr)
            .iter()
            .map(|(_, paper, s)| (s.max_roll_deg - paper).powi(2))
            .sum::<f64>()
    };
    let (mut a, mut b) = (0.2, 1.0);
    let r = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..40 {
        let (c, d) = (b - r * (b - a), a + r * (b - a));
        if cost(c) < cost(d) {
            b = d;
        } else {
            a = c;
        }
    }
    let mr = 0.5 * (a + b);
    println!("motion ratio {mr:.4}, cost {:.5} deg^2", cost(mr));
    for (kmh, paper, s) in physical_rolls(mr) {
        println!(
            "{kmh} km/h passive: roll {:.3} (paper {paper}) deg, min load {:.0} N at {}",
            s.max_roll_deg, s.min_wheel_load.load_n, s.min_wheel_load.wheel
        );
    }
}

/// The eight residuals over their targets (roll 0.1 deg, load 5 %).
fn weighted_residuals(x: &[f64]) -> Vec<f64> {
    cases(x)
        .iter()
        .zip(PAPER)
        .flat_map(|(s, (_, _, roll, load))| {
            [
                (s.max_roll_deg - roll) / 0.1,
                (s.min_wheel_load.load_n / load - 1.0) / 0.05,
            ]
        })
        .collect()
}

fn refit_cost(x: &[f64]) -> f64 {
    let springs_plausible = (15.0..=60.0).contains(&x[0]) && (15.0..=60.0).contains(&x[1]);
    if !springs_plausible || x[2] <= 0.05 || x[2] > 1.0 || x[3] <= 0.5 || x[4] < 0.05 || x[4] > 4.0
    {
        return 1e9;
    }
    weighted_residuals(x)
        .iter()
        .map(|r| r.powi(8))
        .sum::<f64>()
        .powf(1.0 / 8.0)
}

fn refit() {
    let starts = [
        [30.0, 49.2, 0.532, 3.81, 0.58],
        [25.0, 40.0, 0.6, 3.6, 0.8],
        [35.0, 58.0, 0.45, 4.0, 0.4],
    ];
    for start in starts {
        let best = nelder_mead(&start, &[3.0, 4.0, 0.05, 0.2, 0.2], refit_cost);
        let r = weighted_residuals(&best);
        let worst = r.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        println!(
            "from {start:?}: springs {:.0} / {:.0} N/m, motion ratio {:.4}, ramp {:.3} deg over {:.3} s; \
largest weighted residual {worst:.3} ({})",
            best[0] * 1e3,
            best[1] * 1e3,
            best[2],
            best[3],
            best[4],
            if worst <= 1.0 {
                "every target met"
            } else {
                "targets not met"
            }
        );
        for (k, (kmh, bar, _, _)) in PAPER.iter().enumerate() {
            println!(
                "  {kmh} km/h {bar:?}: roll {:+.3} deg, load {:+.2} %",
                r[2 * k] * 0.1,
                r[2 * k + 1] * 5.0
            );
        }
    }
}

fn main() {
    match std::env::args().nth(1).as_deref() {
        Some("physical") => return fit_physical(),
        Some("refit") => return refit(),
        _ => {}
    }
    let start: Vec<f64> = std::env::args()
        .skip(1)
        .map(|s| s.parse().unwrap())
        .collect();
    let start = if start.len() == 5 {
        start
    } else {
        vec![28.0, 47.8, 0.489, 3.6, 1.0]
    };
    let best = nelder_mead(&start, &[3.0, 4.0, 0.05, 0.2, 0.3], cost);
    println!(
        "front spring {:.0} N/m, rear spring {:.0} N/m, motion ratio {:.4}, ramp {:.3} deg over {:.3} s, cost {:.3}",
        best[0] * 1e3,
        best[1] * 1e3,
        best[2],
        best[3],
        best[4],
        cost(&best)
    );
    for (s, (kmh, bar, roll, load)) in cases(&best).iter().zip(PAPER) {
        println!(
            "{kmh} km/h {bar:?}: roll {:.2} (paper {roll}) deg, min load {:.0} (paper {load}) N at {}",
            s.max_roll_deg, s.min_wheel_load.load_n, s.min_wheel_load.wheel
        );
    }
}

/// Textbook Nelder-Mead (reflect 1, expand 2, contract 0.5, shrink 0.5).
fn nelder_mead(start: &[f64], steps: &[f64], f: fn(&[f64]) -> f64) -> Vec<f64> {
    let n = start.len();
    let mut pts: Vec<(Vec<f64>, f64)> = (0..=n)
        .map(|k| {
            let mut v = start.to_vec();
            if k > 0 {
                v[k - 1] += steps[k - 1];
            }
            let c = f(&v);
            (v, c)
        })
        .collect();
    for _ in 0..800 {
        pts.sort_by(|a, b| a.1.total_cmp(&b.1));
        if pts[n].1 - pts[0].1 < 1e-4 {
            break;
        }
        let centroid: Vec<f64> = (0..n)
            .map(|d| pts[..n].iter().map(|p| p.0[d]).sum::<f64>() / n as f64)
            .collect();
        let along = |t: f64| -> Vec<f64> {
            (0..n)
                .map(|d| centroid[d] + t * (pts[n].0[d] - centroid[d]))
                .collect()
        };
        let xr = along(-1.0);
        let fr = f(&xr);
        if fr < pts[0].1 {
            let xe = along(-2.0);
            let fe = f(&xe);
            pts[n] = if fe < fr { (xe, fe) } else { (xr, fr) };
        } else if fr < pts[n - 1].1 {
            pts[n] = (xr, fr);
        } else {
            let xc = along(0.5);
            let fc = f(&xc);
            if fc < pts[n].1 {
                pts[n] = (xc, fc);
            } else {
                let best = pts[0].0.clone();
                for p in pts.iter_mut().skip(1) {
                    p.0 = (0..n).map(|d| best[d] + 0.5 * (p.0[d] - best[d])).collect();
                    p.1 = f(&p.0);
                }
            }
        }
    }
    pts.sort_by(|a, b| a.1.total_cmp(&b.1));
    pts.swap_remove(0).0
}
