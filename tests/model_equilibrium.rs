//! Static equilibrium and steady-state cornering sanity of the vehicle model.

use rollplant::maneuver::SteeringRule;
use rollplant::model::{BarMode, Inputs, State, Vehicle, VehicleParams, rk4_step};
use rollplant::sim::{SimSettings, simulate};

fn vehicle() -> Vehicle {
    Vehicle::new(VehicleParams::paper())
}

fn hold(deg: f64) -> SteeringRule {
    SteeringRule::parse(
        "hold",
        &format!("time_s,road_wheel_angle_deg\n0,0\n0.5,{deg}\n"),
    )
    .unwrap()
}

#[test]
fn straight_driving_stays_at_static_equilibrium() {
    let v = vehicle();
    // The derived static loads of model.md: 5514 N front, 4542 N rear, each wheel.
    let loads = v.static_loads();
    for (k, expected) in [5514.0, 5514.0, 4542.0, 4542.0].into_iter().enumerate() {
        assert!((loads[k] - expected).abs() < 1.0, "wheel {k}: {}", loads[k]);
    }
    for bar in [BarMode::None, BarMode::Passive, BarMode::Active] {
        let mut x = State::straight(60.0 / 3.6);
        let u = Inputs::new(bar, 60.0 / 3.6);
        let mut out = None;
        for k in 0..5000 {
            out = Some(rk4_step(&v, &mut x, &u, 1e-3, k as f64 * 1e-3).unwrap());
        }
        let out = out.unwrap();
        assert_eq!(x.roll, 0.0, "{bar:?}");
        assert_eq!(x.heave, 0.0);
        for (k, expected) in [5514.0, 5514.0, 4542.0, 4542.0].into_iter().enumerate() {
            assert!(
                (out.wheel_load[k] - expected).abs() < 1.0,
                "{bar:?} wheel {k}: {}",
                out.wheel_load[k]
            );
        }
        assert!((x.vx - 60.0 / 3.6).abs() < 1e-12 && x.y == 0.0 && x.yaw == 0.0);
    }
}

#[test]
fn steady_cornering_is_physically_consistent() {
    let v = vehicle();
    let p = v.params().clone();
    let s = SimSettings {
        speed: 60.0 / 3.6,
        bar_mode: BarMode::Passive,
        hold_speed: true,
        dt: 1e-3,
        duration: 12.0,
    };
    let (samples, end) = simulate(&v, &hold(2.0), &s).unwrap();
    let o = samples.last().unwrap().out;
    // Steady state: lateral acceleration equals yaw rate times speed.
    assert!(
        (o.lateral_accel - o.yaw_rate * o.speed).abs() < 0.02,
        "{} vs {}",
        o.lateral_accel,
        o.yaw_rate * o.speed
    );
    // A left turn rolls the body left side up and moves load to the right wheels.
    assert!(o.lateral_accel > 2.0 && o.roll > 0.0);
    assert!(o.wheel_load[1] > o.wheel_load[0] && o.wheel_load[3] > o.wheel_load[2]);
    assert!(o.load_transfer_ratio[0] > 0.0 && o.load_transfer_ratio[1] > 0.0);
    // Vertical equilibrium: the tires carry the whole weight.
    let weight = p.total_mass() * p.body.gravity_mps2;
    assert!((o.wheel_load.iter().sum::<f64>() - weight).abs() < 1.0);
    let radius = o.speed / o.yaw_rate;
    // Understeer: more road-wheel angle than the kinematic (Ackermann) angle L / R.
    assert!(2f64.to_radians() > p.wheelbase() / radius, "R = {radius}");
    assert!(end.vx > 0.0);
}

#[test]
fn mirrored_steering_gives_mirrored_motion() {
    let v = vehicle();
    let s = SimSettings {
        speed: 75.0 / 3.6,
        bar_mode: BarMode::Passive,
        hold_speed: true,
        dt: 1e-3,
        duration: 4.0,
    };
    let (left, _) = simulate(&v, &hold(3.0), &s).unwrap();
    let (right, _) = simulate(&v, &hold(-3.0), &s).unwrap();
    for (l, r) in left.iter().zip(&right).step_by(100) {
        let (l, r) = (l.out, r.out);
        assert!(
            (l.roll + r.roll).abs() < 1e-12 && (l.y + r.y).abs() < 1e-9,
            "t roll {} {}",
            l.roll,
            r.roll
        );
        assert!(
            (l.wheel_load[0] - r.wheel_load[1]).abs() < 1e-6
                && (l.wheel_load[2] - r.wheel_load[3]).abs() < 1e-6
        );
    }
}

#[test]
fn the_bar_cuts_load_transfer_and_roll() {
    let v = vehicle();
    let run = |bar| {
        let s = SimSettings {
            speed: 60.0 / 3.6,
            bar_mode: bar,
            hold_speed: true,
            dt: 1e-3,
            duration: 10.0,
        };
        simulate(&v, &hold(2.0), &s).unwrap().0.last().unwrap().out
    };
    let (none, passive) = (run(BarMode::None), run(BarMode::Passive));
    assert!(passive.roll < none.roll);
    assert!(passive.load_transfer_ratio[1] < none.load_transfer_ratio[1]);
    assert!(passive.bar_force[0] > 0.0 && none.bar_force == [0.0; 2]);
}
