//! The fast right-hand side against the one first written (`rollplant_model::model::reference`,
//! the model crate's `reference` feature) along the paper's runs. Here rather than in the model
//! crate because the runs play the steering rules of `rollplant::maneuver`.
#![allow(clippy::needless_range_loop)]

use rollplant::maneuver::{self, SteeringRule};
use rollplant::model::reference::rk4_step_reference;
use rollplant::model::{
    BarMode, BarTravel, Inputs, Outputs, State, Vehicle, VehicleParams, rk4_step,
};

const DT: f64 = 1e-3;

fn paper_fig5() -> SteeringRule {
    maneuver::named("paper-fig5").unwrap()
}

/// Max |roll| (deg), min wheel load (N) and final state of `steps` steps of `rule`, on the
/// same time grid as `sim::simulate`.
fn run(
    step: impl Fn(&mut State, &Inputs, f64) -> Outputs,
    rule: &SteeringRule,
    bar: BarMode,
    kmh: f64,
    steps: u32,
) -> (f64, f64, State) {
    let mut x = State::straight(kmh / 3.6);
    let mut u = Inputs::new(bar, kmh / 3.6);
    let (mut max_roll, mut min_load) = (0.0f64, f64::INFINITY);
    for k in 0..steps {
        let t = f64::from(k) * DT;
        u.road_wheel_angle = rule.angle_at(t);
        let out = step(&mut x, &u, t);
        max_roll = max_roll.max(out.roll.to_degrees().abs());
        min_load = out.wheel_load.iter().fold(min_load, |m, &f| m.min(f));
    }
    (max_roll, min_load, x)
}

#[test]
fn paper_fig5_at_75_kmh_with_the_bar_matches_the_reference() {
    let v = Vehicle::new(VehicleParams::paper());
    let rule = paper_fig5();
    let steps = 8_000; // `rollplant reproduce`'s 8 s
    let fast = run(
        |x, u, t| rk4_step(&v, x, u, DT, t).unwrap(),
        &rule,
        BarMode::Passive,
        75.0,
        steps,
    );
    let slow = run(
        |x, u, _| rk4_step_reference(&v, x, u, DT),
        &rule,
        BarMode::Passive,
        75.0,
        steps,
    );
    println!(
        "max roll {:e} deg apart, min load {:e} N apart",
        fast.0 - slow.0,
        fast.1 - slow.1
    );
    assert!(
        (fast.0 - slow.0).abs() < 1e-6,
        "max roll {} vs {} deg",
        fast.0,
        slow.0
    );
    assert!(
        (fast.1 - slow.1).abs() < 1e-3,
        "min load {} vs {} N",
        fast.1,
        slow.1
    );
    // The whole trajectory, not only the two figures: every state within 1e-9 of its
    // scale (positions 1e-9 of the 100 m travelled).
    for ((name, a), (_, b)) in fast.2.named_values().into_iter().zip(slow.2.named_values()) {
        let scale = match name {
            "x" | "y" => 100.0,
            _ => b.abs().max(1e-6),
        };
        assert!((a - b).abs() <= 1e-9 * scale, "{name}: {a} vs {b}");
    }
}

/// Every rate of the fast right-hand side within `tol` of the reference's, relative to that
/// rate's largest magnitude along a reference run (so that rates passing through zero do not
/// demand a relative accuracy below rounding).
fn assert_rates_agree(v: &Vehicle, rule: &SteeringRule, bar: BarMode, kmh: f64, tol: f64) {
    let mut x = State::straight(kmh / 3.6);
    let mut u = Inputs::new(bar, kmh / 3.6);
    let mut pairs = Vec::new();
    for k in 0..6_000u32 {
        u.road_wheel_angle = rule.angle_at(f64::from(k) * DT);
        if k % 10 == 0 {
            pairs.push((v.derivative(&x, &u), v.derivative_reference(&x, &u)));
        }
        rk4_step_reference(v, &mut x, &u, DT);
    }
    let mut scale = [0.0f64; rollplant::model::STATE_DIM];
    for (_, (r, _)) in &pairs {
        for (s, (_, b)) in scale.iter_mut().zip(r.named_values()) {
            *s = s.max(b.abs());
        }
    }
    for ((fr, fo), (rr, ro)) in &pairs {
        for (k, ((name, a), (_, b))) in fr
            .named_values()
            .into_iter()
            .zip(rr.named_values())
            .enumerate()
        {
            assert!(
                (a - b).abs() <= tol * scale[k].max(1e-12),
                "{bar:?} {kmh} km/h, d{name}/dt: {a} vs {b}"
            );
        }
        for k in 0..4 {
            assert!((fo.wheel_load[k] - ro.wheel_load[k]).abs() <= 1e-9);
        }
        // 1e-12 of the force, or of 10 kN where the per-wheel reading's output is a small
        // difference of two large wheel forces.
        for i in 0..2 {
            let (a, b) = (fo.bar_force[i], ro.bar_force[i]);
            assert!(
                (a - b).abs() <= 1e-12 * b.abs().max(1e4),
                "bar force {a} vs {b}"
            );
        }
        // sqrt for hypot and the own atan2: an ulp or two.
        assert!((fo.speed - ro.speed).abs() <= 2.0 * f64::EPSILON * ro.speed);
        assert!((fo.sideslip - ro.sideslip).abs() <= 4.0 * f64::EPSILON * ro.sideslip.abs());
    }
}

#[test]
fn every_rate_matches_the_reference_along_the_paper_runs() {
    let v = Vehicle::new(VehicleParams::paper());
    let rule = paper_fig5();
    for bar in [BarMode::None, BarMode::Passive] {
        for kmh in [60.0, 75.0] {
            assert_rates_agree(&v, &rule, bar, kmh, 1e-10);
        }
    }
    let mut p = VehicleParams::paper();
    p.stabilizer_bar.travel = BarTravel::PerWheel;
    assert_rates_agree(&Vehicle::new(p), &rule, BarMode::Passive, 60.0, 1e-10);
    let physical = Vehicle::new(VehicleParams::physical());
    for bar in [BarMode::Passive, BarMode::Active] {
        assert_rates_agree(&physical, &rule, bar, 75.0, 1e-10);
    }
}

#[test]
fn the_avx2_path_gives_the_baseline_bits() {
    let avx2 = Vehicle::new(VehicleParams::paper());
    if !avx2.uses_avx2() {
        println!("this CPU has no AVX2: only the baseline path exists here, nothing to compare");
        return;
    }
    let baseline = avx2.clone().with_baseline_simd();
    assert!(!baseline.uses_avx2());
    let rule = paper_fig5();
    let mut per_wheel = VehicleParams::paper();
    per_wheel.stabilizer_bar.travel = BarTravel::PerWheel;
    let per_wheel = Vehicle::new(per_wheel);
    let physical = Vehicle::new(VehicleParams::physical());
    let cases = [
        (
            &physical,
            &physical.clone().with_baseline_simd(),
            BarMode::Passive,
            75.0,
        ),
        (&avx2, &baseline, BarMode::Passive, 75.0),
        (&avx2, &baseline, BarMode::None, 60.0),
        (
            &per_wheel,
            &per_wheel.clone().with_baseline_simd(),
            BarMode::Passive,
            60.0,
        ),
    ];
    for (fast, base, bar, kmh) in cases {
        let (mut a, mut b) = (State::straight(kmh / 3.6), State::straight(kmh / 3.6));
        let mut u = Inputs::new(bar, kmh / 3.6);
        for k in 0..4000u32 {
            let t = f64::from(k) * DT;
            u.road_wheel_angle = rule.angle_at(t);
            let (oa, ob) = (
                rk4_step(fast, &mut a, &u, DT, t).unwrap(),
                rk4_step(base, &mut b, &u, DT, t).unwrap(),
            );
            assert_eq!(
                a.named_values().map(|(_, v)| v.to_bits()),
                b.named_values().map(|(_, v)| v.to_bits()),
                "{bar:?} {kmh} km/h, step {k}"
            );
            assert_eq!(oa, ob);
            let (da, db) = (fast.derivative(&a, &u), base.derivative(&b, &u));
            assert_eq!(da.0.named_values(), db.0.named_values());
        }
    }
}
