//! Near a standstill the model stays physical: a car at rest has no lateral acceleration
//! whatever the steering, and a car driven from 0 to 5 km/h and back with the wheels steered
//! keeps a finite, small lateral acceleration and sideslip. Driving speeds are unchanged
//! (tests/determinism.rs holds their bits).

use rollplant::model::{BarMode, Drive, Inputs, State, Vehicle, VehicleParams, rk4_step};

const DT: f64 = 1e-3;

#[test]
fn a_steered_car_at_rest_has_no_lateral_acceleration() {
    let v = Vehicle::new(VehicleParams::paper());
    for deg in [-20.0f64, 5.0, 30.0] {
        let mut x = State::straight(0.0);
        let mut u = Inputs::new(BarMode::Passive, 0.0);
        u.road_wheel_angle = deg.to_radians();
        let mut worst = 0.0f64;
        for k in 0..2_000 {
            let out = rk4_step(&v, &mut x, &u, DT, k as f64 * DT).unwrap();
            worst = worst.max(out.lateral_accel.abs());
        }
        println!("at rest, {deg} deg steering: max |a_y| {worst:.2e} m/s^2");
        assert!(worst < 0.01, "{deg} deg: {worst} m/s^2");
    }
}

#[test]
fn from_0_to_5_kmh_and_back_with_the_wheels_steered() {
    let v = Vehicle::new(VehicleParams::paper());
    let mut x = State::straight(0.0);
    let mut u = Inputs::new(BarMode::Passive, 0.0);
    u.road_wheel_angle = 10f64.to_radians();
    let (mut max_ay, mut max_beta, mut max_step) = (0.0f64, 0.0f64, 0.0f64);
    let mut last_ay = 0.0;
    // The set-point ramps 0 -> 5 km/h over 4 s, holds 2 s, ramps back over 4 s, then 0 for 3 s.
    for k in 0..13_000u64 {
        let t = k as f64 * DT;
        let kmh = if t < 4.0 {
            5.0 * t / 4.0
        } else if t < 6.0 {
            5.0
        } else {
            (5.0 * (10.0 - t) / 4.0).max(0.0)
        };
        u.drive = Drive::Hold(kmh / 3.6);
        let out = rk4_step(&v, &mut x, &u, DT, t).unwrap();
        max_ay = max_ay.max(out.lateral_accel.abs());
        max_beta = max_beta.max(out.sideslip.abs());
        max_step = max_step.max((out.lateral_accel - last_ay).abs());
        last_ay = out.lateral_accel;
    }
    // At 5 km/h on a 10 deg lock (radius about 16 m) the kinematic lateral acceleration is
    // v^2 / R = 0.12 m/s^2; the tyres' own cannot be far above it.
    let r = 2.8 / 10f64.to_radians().tan();
    let kinematic = (5.0 / 3.6f64).powi(2) / r;
    println!(
        "0-5-0 km/h at 10 deg: max |a_y| {max_ay:.3} m/s^2 (kinematic at 5 km/h {kinematic:.3}), \
         max |beta| {:.2} deg, largest change in one step {max_step:.2e} m/s^2, final speed {:.3} m/s",
        max_beta.to_degrees(),
        x.vx
    );
    assert!(max_ay < 3.0 * kinematic, "{max_ay}");
    assert!(max_beta.to_degrees() < 10.0, "{}", max_beta.to_degrees());
    assert!(max_step < 0.05, "{max_step}");
    assert!(
        x.vx.abs() < 0.01 && last_ay.abs() < 0.01,
        "at rest again: {} {last_ay}",
        x.vx
    );
}
