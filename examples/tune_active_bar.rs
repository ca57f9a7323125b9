//! How the active-bar PID gains of `hil-config/ecu.toml` were chosen: paper-fig5 at 75 km/h,
//! plant and controller in lockstep through the real CAN frames (ROLL_STATE in, ABAR_CMD out
//! every 5 ms), over a grid of gains. Prints max roll, min wheel load and the peak torque.
//!
//! `cargo run --release --example tune_active_bar`

use rollplant::bench::{ActiveBarPid, PidSettings};
use rollplant::can::{
    AbarCmd, BarMode as CanBar, Codec, PlantCtrl, RollState, RunCommand, SteerCmd, WheelLoads, e2e,
};
use rollplant::maneuver::SteeringRule;
use rollplant::plant::{TickTiming, plant_from};

fn run(s: Option<PidSettings>) -> (f64, f64, f64) {
    let codec = Codec::embedded().unwrap();
    let mut plant = plant_from(
        None,
        None,
        Some(75.0),
        Some(rollplant::model::BarMode::Active),
    )
    .unwrap();
    let rule = SteeringRule::load("paper-fig5").unwrap();
    let mut pid = s.map(ActiveBarPid::new);
    let (mut sc, mut ac) = (15u8, 15u8);
    let (mut roll, mut rate) = (0.0, 0.0);
    let (mut max_roll, mut min_load, mut peak) = (0.0f64, f64::INFINITY, 0.0f64);
    plant.receive(
        &codec.encode(&PlantCtrl {
            run: RunCommand::Run,
            speed_setpoint: 75.0 / 3.6,
            bar_mode: CanBar::Active,
        }),
        0,
    );
    for k in 0..8000u64 {
        let now = k * 1_000_000;
        sc = e2e::next_counter(sc);
        plant.receive(
            &codec.encode(&SteerCmd {
                road_wheel_angle: rule.angle_at(k as f64 * 1e-3),
                counter: sc,
            }),
            now,
        );
        if k % 5 == 0 {
            let t = pid
                .as_mut()
                .map_or([0.0; 2], |p| p.update(roll, rate, 0.005));
            peak = peak.max(t[0].abs()).max(t[1].abs());
            ac = e2e::next_counter(ac);
            plant.receive(
                &codec.encode(&AbarCmd {
                    bar_torque_front: t[0],
                    bar_torque_rear: t[1],
                    counter: ac,
                }),
                now,
            );
        }
        plant.tick(now, TickTiming::default(), &mut |f| {
            if let Ok(r) = codec.decode::<RollState>(f) {
                (roll, rate) = (r.roll_angle, r.roll_rate);
                max_roll = max_roll.max(r.roll_angle.to_degrees().abs());
            }
            if let Ok(w) = codec.decode::<WheelLoads>(f) {
                min_load = min_load.min(
                    w.front_left
                        .min(w.front_right)
                        .min(w.rear_left)
                        .min(w.rear_right),
                );
            }
        });
    }
    (max_roll, min_load, peak)
}

fn main() {
    let (r, l, _) = run(None);
    println!("no controller: max roll {r:.3} deg, min load {l:.0} N");
    for kp in [200.0, 400.0, 600.0, 900.0] {
        for kd in [0.0, 20.0, 50.0] {
            for ki in [0.0, 500.0, 2000.0] {
                for share in [0.5, 0.6] {
                    let s = PidSettings {
                        kp: kp * 180.0 / std::f64::consts::PI,
                        ki: ki * 180.0 / std::f64::consts::PI,
                        kd: kd * 180.0 / std::f64::consts::PI,
                        torque_limit_nm: 3000.0,
                        front_share: share,
                    };
                    let (r, l, p) = run(Some(s));
                    println!(
                        "kp {kp:5} N m/deg, kd {kd:4} N m s/deg, ki {ki:5} N m/(deg s), front {share}: max roll {r:.3} deg, min load {l:.0} N, peak torque {p:.0} N m"
                    );
                }
            }
        }
    }
}
