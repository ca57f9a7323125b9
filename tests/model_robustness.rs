//! Bad states and extreme inputs: lift-off, non-finite detection, the active bar's limits, and
//! the per-wheel reading of eq. (3).

use rollplant::maneuver::SteeringRule;
use rollplant::model::{BarMode, BarTravel, Inputs, State, Vehicle, VehicleParams, rk4_step};
use rollplant::sim::{SimSettings, Summary, simulate};

fn hold(deg: f64) -> SteeringRule {
    SteeringRule::parse(
        "hold",
        &format!("time_s,road_wheel_angle_deg\n0,0\n0.3,{deg}\n"),
    )
    .unwrap()
}

#[test]
fn a_non_finite_state_is_an_error_and_the_state_is_kept() {
    let v = Vehicle::new(VehicleParams::paper());
    let mut x = State::straight(20.0);
    x.roll_rate = f64::NAN;
    let before = x;
    let e = rk4_step(&v, &mut x, &Inputs::new(BarMode::Passive, 20.0), 1e-3, 1.25).unwrap_err();
    assert_eq!(e.time_s, 1.25);
    assert!(e.to_string().contains("non-finite state"), "{e}");
    assert_eq!(
        x.named_values().map(|(_, v)| v.to_bits()),
        before.named_values().map(|(_, v)| v.to_bits())
    );

    let mut y = State::straight(20.0);
    let mut u = Inputs::new(BarMode::Passive, 20.0);
    u.road_wheel_angle = f64::INFINITY;
    assert!(rk4_step(&v, &mut y, &u, 1e-3, 0.0).is_err());
}

#[test]
fn wheels_lift_off_but_never_pull() {
    // 30 deg of road-wheel angle at 120 km/h with no bar: far past the limit.
    let v = Vehicle::new(VehicleParams::paper());
    let s = SimSettings {
        speed: 120.0 / 3.6,
        bar_mode: BarMode::None,
        hold_speed: true,
        dt: 1e-3,
        duration: 3.0,
    };
    match simulate(&v, &hold(30.0), &s) {
        Ok((samples, _)) => {
            let summary = Summary::of(&samples);
            assert!(
                samples
                    .iter()
                    .all(|s| s.out.wheel_load.iter().all(|&f| f >= 0.0))
            );
            assert!(summary.wheel_lift_off, "{summary:?}");
            assert!(
                summary
                    .max_load_transfer_ratio
                    .iter()
                    .any(|&r| (r - 1.0).abs() < 1e-12)
            );
        }
        // Diverging is allowed only as a reported error, never as a NaN in the outputs.
        Err(e) => assert!(e.to_string().contains("non-finite")),
    }
}

#[test]
fn the_active_bar_is_limited_and_lags() {
    let v = Vehicle::new(VehicleParams::paper());
    let act = v.params().active_bar;
    let mut x = State::straight(20.0);
    let mut u = Inputs::new(BarMode::Active, 20.0);
    u.bar_torque_cmd = [-10.0 * act.torque_limit_nm, 0.5 * act.torque_limit_nm];
    let steps = (act.time_constant_s / 1e-3).round() as usize;
    for k in 0..steps {
        rk4_step(&v, &mut x, &u, 1e-3, k as f64 * 1e-3).unwrap();
    }
    // One time constant: 63 % of the (limited) target.
    let reached = 1.0 - (-1.0f64).exp();
    assert!(
        (x.bar_torque[0] / -act.torque_limit_nm - reached).abs() < 0.01,
        "{:?}",
        x.bar_torque
    );
    assert!((x.bar_torque[1] / (0.5 * act.torque_limit_nm) - reached).abs() < 0.01);
    for k in 0..2000 {
        rk4_step(&v, &mut x, &u, 1e-3, k as f64 * 1e-3).unwrap();
    }
    assert!(x.bar_torque[0] >= -act.torque_limit_nm * (1.0 + 1e-12));
    // Ignored outside active mode: the delivered torque decays to zero.
    u.bar_mode = BarMode::Passive;
    for k in 0..2000 {
        rk4_step(&v, &mut x, &u, 1e-3, k as f64 * 1e-3).unwrap();
    }
    assert!(
        x.bar_torque.iter().all(|t| t.abs() < 1e-6),
        "{:?}",
        x.bar_torque
    );
}

#[test]
fn counter_roll_torque_reduces_roll() {
    let v = Vehicle::new(VehicleParams::paper());
    let run = |torque: f64| {
        let mut x = State::straight(60.0 / 3.6);
        let mut u = Inputs::new(BarMode::Active, 60.0 / 3.6);
        u.road_wheel_angle = 2f64.to_radians();
        u.bar_torque_cmd = [torque; 2];
        for k in 0..5000 {
            rk4_step(&v, &mut x, &u, 1e-3, k as f64 * 1e-3).unwrap();
        }
        x.roll
    };
    assert!(run(-1500.0) < 0.8 * run(0.0));
}

#[test]
fn the_per_wheel_reading_of_eq_3_feeds_roll() {
    // model.md: reading z as each wheel's own travel makes the bar destabilising.
    let mut p = VehicleParams::paper();
    let diff = Vehicle::new(p.clone());
    p.stabilizer_bar.travel = BarTravel::PerWheel;
    let per_wheel = Vehicle::new(p);
    let s = SimSettings {
        speed: 60.0 / 3.6,
        bar_mode: BarMode::Passive,
        hold_speed: true,
        dt: 1e-3,
        duration: 6.0,
    };
    let none = SimSettings {
        bar_mode: BarMode::None,
        ..s
    };
    let roll = |v: &Vehicle, s: &SimSettings| {
        Summary::of(&simulate(v, &hold(2.0), s).unwrap().0).max_roll_deg
    };
    let (r_none, r_diff, r_per_wheel) = (roll(&diff, &none), roll(&diff, &s), roll(&per_wheel, &s));
    assert!(
        r_diff < r_none && r_per_wheel > r_none,
        "{r_none} {r_diff} {r_per_wheel}"
    );
}
