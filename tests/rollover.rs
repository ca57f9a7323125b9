//! A rollover stops everything: `simulate` ends the run at it, says when, and exits 3; the plant
//! raises Rollover, goes Faulted, freezes the state and keeps publishing it with the fault until
//! a Reset. A tall car (CG 1.2 m above the roll axis instead of 0.58) rolls over in a fishhook at
//! 100 km/h; the paper's car does not.

mod common;

use std::process::Command;

use common::bus::Bus;
use rollplant::bus::FaultBits;
use rollplant::config::{load_plant, parse_vehicle};
use rollplant::maneuver::SteeringRule;
use rollplant::model::{BarMode, PAPER_VEHICLE_TOML, Vehicle, VehicleParams};
use rollplant::plant::{Plant, PlantMode, TickTiming, run_command};
use rollplant::sim::{SimSettings, Summary, simulate};

const TALL: &str = "cg_to_roll_axis_m = 1.20";

fn tall_toml() -> String {
    let t = PAPER_VEHICLE_TOML.replacen("cg_to_roll_axis_m = 0.58", TALL, 1);
    assert!(t.contains(TALL));
    t
}

fn tall() -> VehicleParams {
    parse_vehicle("tall.toml", &tall_toml()).unwrap()
}

fn fishhook(params: VehicleParams) -> (Vec<rollplant::sim::Sample>, Summary) {
    let rule = SteeringRule::load("fishhook").unwrap();
    let s = SimSettings {
        speed: 100.0 / 3.6,
        bar_mode: BarMode::Passive,
        hold_speed: true,
        dt: 1e-3,
        duration: rule.duration_s,
    };
    let limit = params.body.rollover_roll_rad;
    let (samples, _) = simulate(&Vehicle::new(params), &rule, &s).unwrap();
    let summary = Summary::of_vehicle(&samples, limit);
    (samples, summary)
}

#[test]
fn simulate_stops_at_the_rollover_and_says_when() {
    let (samples, s) = fishhook(tall());
    let at = s.rolled_over_at_s.expect("the tall car rolls over");
    assert_eq!(
        samples.last().unwrap().time,
        at,
        "the run ends at the rollover"
    );
    assert!(
        s.max_roll_deg > 30.0 && s.max_roll_deg < 31.0,
        "{}",
        s.max_roll_deg
    );
    println!("tall car, fishhook at 100 km/h: rolled over at {at:.3} s");
    let (_, paper) = fishhook(VehicleParams::paper());
    assert_eq!(
        paper.rolled_over_at_s, None,
        "max roll {}",
        paper.max_roll_deg
    );
}

#[test]
fn the_cli_exits_3_on_a_rollover_and_0_otherwise() {
    let path = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("tall.toml");
    std::fs::write(&path, tall_toml()).unwrap();
    let bin = env!("CARGO_BIN_EXE_rollplant");
    let out = Command::new(bin)
        .args([
            "simulate",
            "--maneuver",
            "fishhook",
            "--speed-kmh",
            "100",
            "--json",
        ])
        .arg("--vehicle")
        .arg(&path)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(json["rolled_over_at_s"].as_f64().unwrap() > 1.0);
    assert!(String::from_utf8_lossy(&out.stderr).contains("rolled over at"));
    let ok = Command::new(bin)
        .args(["simulate", "--maneuver", "paper-fig5", "--speed-kmh", "75"])
        .output()
        .unwrap();
    assert!(ok.status.success());
    assert!(!String::from_utf8_lossy(&ok.stdout).contains("ROLLED OVER"));
}

#[test]
fn the_plant_faults_freezes_and_waits_for_a_reset() {
    let bus = Bus::new();
    let mut settings = load_plant(None).unwrap();
    settings.speed = 100.0 / 3.6;
    let mut plant = Plant::new(Vehicle::new(tall()), bus.profile.clone(), settings);
    let rule = SteeringRule::load("fishhook").unwrap();
    let mut statuses = Vec::new();
    let mut frozen_at = None;
    let tick = |plant: &mut Plant, k: u64, frames: &[rollplant::can::Frame]| {
        for f in frames {
            plant.receive(f, k * 1_000_000);
        }
        let mut sent = Vec::new();
        plant.tick(k * 1_000_000, TickTiming::default(), &mut |f| sent.push(*f));
        sent.iter()
            .filter_map(|f| bus.status(f))
            .collect::<Vec<_>>()
    };
    for k in 0..6_000u64 {
        let deg = rule.angle_at(k as f64 * 1e-3).to_degrees();
        statuses.extend(tick(&mut plant, k, &[bus.steer(deg, k)]));
        if frozen_at.is_none() && plant.state().roll.abs() > 30f64.to_radians() {
            frozen_at = Some((k, *plant.state()));
        }
    }
    let (k, state) = frozen_at.expect("the tall plant rolls over");
    assert_eq!(plant.state(), &state, "frozen since tick {k}");
    let after: Vec<_> = statuses.iter().filter(|s| s.tick > k + 100).collect();
    assert!(!after.is_empty());
    assert!(
        after
            .iter()
            .all(|s| s.mode == PlantMode::Faulted && s.faults.contains(FaultBits::ROLLOVER)),
        "{after:?}"
    );
    // A Reset brings it back: Idle at the start state.
    let reset = bus.ctrl(run_command::RESET, 100.0, 1.0);
    let mut idle = Vec::new();
    for j in 0..200 {
        idle.extend(tick(&mut plant, 6_000 + j, &[reset]));
    }
    assert_eq!(plant.state().roll, 0.0);
    assert_eq!(idle.last().unwrap().mode, PlantMode::Idle);
    println!("plant rolled over at tick {k}, faulted and frozen until the reset");
}
