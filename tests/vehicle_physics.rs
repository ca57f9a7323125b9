//! Out-of-sample physics checks: each figure of the model against a closed form computed from the
//! parameter file alone (`rollplant::analysis::closed_form`, which never calls the model), on
//! both shipped vehicles. None of these figures was fitted: the calibration
//! (`tests/calibration_residuals.rs`) only ever saw the paper's eight transient figures.

use nalgebra::{SMatrix, SVector};
use rollplant::analysis::{Cornering, closed_form, modes};
use rollplant::maneuver;
use rollplant::model::{
    BarMode, BarTravel, INPUT_DIM, Inputs, ModeKind, STATE_DIM, State, Vehicle, VehicleParams,
    rk4_step,
};
use rollplant::sim::{SimSettings, simulate};

const SPEED: f64 = 75.0 / 3.6;

fn vehicles() -> [(&'static str, VehicleParams); 2] {
    [
        ("vehicle.toml", VehicleParams::paper()),
        ("vehicle-physical.toml", VehicleParams::physical()),
    ]
}

fn within(what: &str, model: f64, estimate: f64, tolerance: f64) {
    let e = model / estimate - 1.0;
    println!(
        "{what}: model {model:.4}, reference {estimate:.4}, {:+.2} %",
        100.0 * e
    );
    assert!(e.abs() <= tolerance, "{what}: {model} vs {estimate}");
}

#[test]
fn wheel_hop_and_body_modes_within_5_percent_of_the_closed_forms() {
    for (name, p) in vehicles() {
        let v = Vehicle::new(p.clone());
        for bar in [BarMode::None, BarMode::Passive] {
            let rows = modes(&v, SPEED, bar).unwrap();
            let hz = |kind| {
                rows.iter()
                    .find(|r| r.mode.kind == kind)
                    .unwrap_or_else(|| panic!("{name}: no {kind:?}"))
                    .mode
                    .natural_frequency_hz
            };
            let bp = closed_form::bounce_pitch(&p);
            let tag = |m: &str| format!("{name} {bar:?} {m} (Hz)");
            within(
                &tag("front wheel hop"),
                hz(ModeKind::FrontWheelHop),
                closed_form::wheel_hop_hz(&p, 0),
                0.05,
            );
            within(
                &tag("rear wheel hop"),
                hz(ModeKind::RearWheelHop),
                closed_form::wheel_hop_hz(&p, 1),
                0.05,
            );
            within(
                &tag("front axle tramp"),
                hz(ModeKind::FrontAxleTramp),
                closed_form::axle_tramp_hz(&p, 0, bar),
                0.05,
            );
            within(
                &tag("rear axle tramp"),
                hz(ModeKind::RearAxleTramp),
                closed_form::axle_tramp_hz(&p, 1, bar),
                0.05,
            );
            within(
                &tag("body bounce"),
                hz(ModeKind::BodyHeave),
                bp.heave_hz,
                0.05,
            );
            within(
                &tag("body pitch"),
                hz(ModeKind::BodyPitch),
                bp.pitch_hz,
                0.05,
            );
            within(
                &tag("body roll"),
                hz(ModeKind::BodyRoll),
                closed_form::roll_hz(&p, bar).unwrap(),
                0.05,
            );
        }
    }
}

fn cornering(p: &VehicleParams, bar: BarMode) -> Cornering {
    Cornering::of(&Vehicle::new(p.clone()), SPEED, bar).unwrap()
}

#[test]
fn steady_state_roll_gradient_within_3_percent_of_the_roll_stiffness_formula() {
    for (name, p) in vehicles() {
        for bar in [BarMode::None, BarMode::Passive] {
            let c = cornering(&p, bar);
            let estimate = closed_form::cornering(&p, bar).unwrap();
            within(
                &format!("{name} {bar:?} roll gradient (deg/g)"),
                c.roll_gradient_deg_per_g,
                estimate.roll_gradient_deg_per_g,
                0.03,
            );
        }
    }
}

#[test]
fn load_transfer_per_axle_and_the_moment_balance() {
    // A bar that reacts on the body (and no bar) keeps the moment balance: each axle's
    // load-transfer couple is its rigid-axle share of the body's roll moment (3 %), and the two
    // add up to the whole moment (1 %), in the linear range and at the sweep's end.
    for (name, p, bar) in [
        ("vehicle.toml", VehicleParams::paper(), BarMode::None),
        (
            "vehicle-physical.toml",
            VehicleParams::physical(),
            BarMode::None,
        ),
        (
            "vehicle-physical.toml",
            VehicleParams::physical(),
            BarMode::Passive,
        ),
    ] {
        let c = cornering(&p, bar);
        for l in [&c.load_transfer_linear, &c.load_transfer_last] {
            let tag = format!("{name} {bar:?} at {:.2} g", l.lateral_accel_g);
            let share = l.estimate_share.unwrap();
            within(
                &format!("{tag} front share"),
                l.axle_share[0],
                share[0],
                0.03,
            );
            within(
                &format!("{tag} rear share"),
                l.axle_share[1],
                share[1],
                0.03,
            );
            within(
                &format!("{tag} moment balance"),
                l.moment_balance,
                1.0,
                0.01,
            );
        }
    }
    // Eq. (1) read literally (the paper's bar on the wheels only) does not: its tires carry
    // KT / (KT + 2 k_b) of the moment, and the model shows exactly that shortfall.
    let p = VehicleParams::paper();
    assert_eq!(p.stabilizer_bar.travel, BarTravel::LeftRightDifference);
    let c = cornering(&p, BarMode::Passive);
    let estimate = closed_form::cornering(&p, BarMode::Passive).unwrap();
    for l in [&c.load_transfer_linear, &c.load_transfer_last] {
        within(
            "paper reading's balance",
            l.moment_balance,
            estimate.moment_balance,
            0.01,
        );
        assert!(l.moment_balance < 0.85, "{}", l.moment_balance);
    }
}

#[test]
fn understeer_gradient_within_10_percent_of_the_single_track_estimate() {
    for (name, p) in vehicles() {
        let st = closed_form::single_track(&p, SPEED);
        for bar in [BarMode::None, BarMode::Passive] {
            let c = cornering(&p, bar);
            println!(
                "{name} {bar:?}: model {:.3} deg/g at the origin, {:.3} up to 0.3 g, {} from 0.3 to 0.6 g; \
single track {:.3} deg/g with aligning moments, {:.3} without",
                c.understeer_gradient_origin_deg_per_g,
                c.understeer_gradient_deg_per_g,
                c.understeer_gradient_high_deg_per_g
                    .map_or("-".into(), |v| format!("{v:.3}")),
                st.understeer_gradient_with_aligning_deg_per_g,
                st.understeer_gradient_deg_per_g
            );
            // At the origin the load transfer has no effect yet (it enters with a_y^2): there
            // the model is the single-track model with aligning moments.
            within(
                &format!("{name} {bar:?} understeer gradient at the origin (deg/g)"),
                c.understeer_gradient_origin_deg_per_g,
                st.understeer_gradient_with_aligning_deg_per_g,
                0.01,
            );
            within(
                &format!("{name} {bar:?} understeer gradient (deg/g)"),
                c.understeer_gradient_deg_per_g,
                st.understeer_gradient_with_aligning_deg_per_g,
                0.10,
            );
        }
    }
}

/// A small step steer, the full model against its linearisation at straight driving: every
/// compared quantity within 2 % of its peak over the first second.
#[test]
fn a_small_step_steer_follows_the_linear_model() {
    const DT: f64 = 1e-3;
    let step = 0.25f64.to_radians();
    for (name, p) in vehicles() {
        let v = Vehicle::new(p);
        let x0 = State::straight(SPEED);
        let u0 = Inputs::new(BarMode::Passive, SPEED);
        let lin = v.linearize(&x0, &u0);
        let du = SVector::<f64, INPUT_DIM>::new(step, 0.0, 0.0);
        let linear_rate = |dx: &SVector<f64, STATE_DIM>| lin.a * dx + lin.b * du;
        let (mut x, mut dx) = (x0, SVector::<f64, STATE_DIM>::zeros());
        let mut u = u0;
        u.road_wheel_angle = step;
        // roll, yaw rate, lateral velocity, FL wheel heave.
        let pick = |s: &SVector<f64, STATE_DIM>| [s[2], s[16], s[15], s[6]];
        let mut err = [0.0f64; 4];
        let mut peak = [0.0f64; 4];
        for k in 0..1000 {
            rk4_step(&v, &mut x, &u, DT, f64::from(k) * DT).unwrap();
            let k1 = linear_rate(&dx);
            let k2 = linear_rate(&(dx + k1 * (0.5 * DT)));
            let k3 = linear_rate(&(dx + k2 * (0.5 * DT)));
            let k4 = linear_rate(&(dx + k3 * DT));
            dx += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (DT / 6.0);
            let (full, lin) = (pick(&(x.to_vector() - x0.to_vector())), pick(&dx));
            for i in 0..4 {
                err[i] = err[i].max((full[i] - lin[i]).abs());
                peak[i] = peak[i].max(full[i].abs());
            }
        }
        for (i, what) in ["roll", "yaw rate", "lateral velocity", "FL wheel heave"]
            .iter()
            .enumerate()
        {
            println!(
                "{name} {what}: largest difference {:.3} % of the peak",
                100.0 * err[i] / peak[i]
            );
            assert!(
                err[i] <= 0.02 * peak[i],
                "{name} {what}: {} of {}",
                err[i],
                peak[i]
            );
        }
    }
    // The linearisation is a proper one: B's steer column is what moves the yaw rate.
    let lin = Vehicle::new(VehicleParams::paper()).linearize(
        &State::straight(SPEED),
        &Inputs::new(BarMode::Passive, SPEED),
    );
    let b: SMatrix<f64, STATE_DIM, INPUT_DIM> = lin.b;
    assert!(b[(16, 0)] > 0.0 && b[(15, 0)] > 0.0);
}

/// `analyze`'s roll gradient against a cornering run of the full model: a slowly increasing
/// steer, roll regressed on lateral acceleration over 0.05-0.3 g by least squares with an
/// intercept (at a constant steer rate the roll lags the lateral acceleration by a nearly
/// constant time, which shifts the line and leaves its slope).
///
/// The ramp is a tenth of the shipped NHTSA rule's rate (1.35 deg/s handwheel, 0.084 deg/s
/// road wheel). At the shipped rate the paper reading agrees within 0.8 %, but the physical
/// file without a bar (roll mode 0.77 Hz, lightly damped) still rings in the 0.05-0.3 g window
/// and reads 21.2 against 19.8 deg/g: that run is not quasi-static.
#[test]
fn analyze_agrees_with_a_slowly_increasing_steer_run() {
    let rule = maneuver::SteeringRule::parse(
        "slow-sis",
        "time_s,road_wheel_angle_deg\n0,0\n1,0\n201,16.875\n",
    )
    .unwrap();
    for (name, p) in vehicles() {
        let v = Vehicle::new(p.clone());
        for bar in [BarMode::None, BarMode::Passive] {
            let s = SimSettings {
                speed: SPEED,
                bar_mode: bar,
                hold_speed: true,
                dt: 1e-3,
                duration: 30.0,
            };
            let (samples, _) = simulate(&v, &rule, &s).unwrap();
            let g = p.body.gravity_mps2;
            let pairs: Vec<(f64, f64)> = samples
                .iter()
                .map(|smp| (smp.out.lateral_accel, smp.out.roll))
                .filter(|(ay, _)| (0.05 * g..=0.3 * g).contains(ay))
                .collect();
            let n = pairs.len();
            assert!(n > 5000, "{name}: only {n} samples in the range");
            let (mx, my) = (
                pairs.iter().map(|p| p.0).sum::<f64>() / n as f64,
                pairs.iter().map(|p| p.1).sum::<f64>() / n as f64,
            );
            let sxy: f64 = pairs.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
            let sxx: f64 = pairs.iter().map(|p| (p.0 - mx).powi(2)).sum();
            let simulated = (sxy / sxx * g).to_degrees();
            within(
                &format!("{name} {bar:?} roll gradient, simulate vs analyze (deg/g)"),
                simulated,
                cornering(&p, bar).roll_gradient_deg_per_g,
                0.03,
            );
        }
    }
}
