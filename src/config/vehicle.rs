//! `hil-config/vehicle.toml`: the vehicle parameters.

use super::{ConfigError, check_range};
use crate::model::limits::SPEED_KMH;
use crate::model::{BarMode, Inputs, State, Vehicle, VehicleParams};

/// Reads, parses and validates a vehicle parameter file.
pub fn load_vehicle(path: &str) -> Result<VehicleParams, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        file: path.to_string(),
        source,
    })?;
    parse_vehicle(path, &text)
}

/// [`load_vehicle`], then [`check_steppable`] at the integration step `dt`, s.
pub fn load_vehicle_for_step(path: &str, dt: f64) -> Result<VehicleParams, ConfigError> {
    let params = load_vehicle(path)?;
    check_steppable(path, &params, dt)?;
    Ok(params)
}

/// The speeds, km/h, at which [`check_steppable`] looks at the handling modes: every km/h up to
/// 20 (the yaw and sideslip modes are fastest at low speed, where the tyres' forces act on a slow
/// car), then every 10 km/h to the top of the speed range.
fn checked_speeds_kmh() -> impl Iterator<Item = f64> {
    (1..=20)
        .map(f64::from)
        .chain((3..=SPEED_KMH.max as u32 / 10).map(|k| f64::from(k * 10)))
}

/// Refuses a vehicle that RK4 cannot step stably at `dt` (s): every value may be in range and
/// the combination still too stiff (a 1 kg unsprung mass on a 1e7 N/m tire hops at 500 Hz, a
/// small yaw inertia turns the yaw mode fast at low speed). The modes are those at rest (ride
/// and actuators, with the bar and the actuator lag) and those driving straight at each speed
/// of the plant's range (every mode of the motion), from [`Vehicle::linearize`]; the error names
/// the mode, where, its frequency and the largest stable step.
pub fn check_steppable(file: &str, p: &VehicleParams, dt: f64) -> Result<(), ConfigError> {
    let vehicle = Vehicle::new(p.clone());
    let no_modes = || ConfigError::NoModes {
        file: file.to_string(),
    };
    let at_rest = vehicle
        .linearize(&State::straight(0.0), &Inputs::new(BarMode::Active, 0.0))
        .ride_modes()
        .ok_or_else(no_modes)?;
    let mut cases = vec![("at rest".to_owned(), at_rest)];
    for kmh in checked_speeds_kmh() {
        let v = kmh / 3.6;
        let modes = vehicle
            .linearize(&State::straight(v), &Inputs::new(BarMode::Active, v))
            .modes()
            .ok_or_else(no_modes)?;
        cases.push((format!("driving straight at {kmh} km/h"), modes));
    }
    for (at, modes) in cases {
        let limiting = modes
            .iter()
            .min_by(|a, b| a.rk4_stable_step().total_cmp(&b.rk4_stable_step()));
        if let Some(m) = limiting
            && (dt.is_nan() || dt > m.rk4_stable_step())
        {
            return Err(ConfigError::Unsteppable {
                file: file.to_string(),
                at,
                mode: m.kind.label(),
                frequency_hz: m.natural_frequency_hz,
                damping_ratio: m.damping_ratio,
                stable_step_s: m.rk4_stable_step(),
                dt_s: dt,
            });
        }
    }
    Ok(())
}

/// Parses and validates vehicle parameters; `file` names the source in errors.
pub fn parse_vehicle(file: &str, text: &str) -> Result<VehicleParams, ConfigError> {
    let params: VehicleParams = toml::from_str(text).map_err(|source| ConfigError::Parse {
        file: file.to_string(),
        source,
    })?;
    validate_vehicle(file, &params)?;
    Ok(params)
}

/// Checks every value against its physically sensible range.
pub fn validate_vehicle(file: &str, p: &VehicleParams) -> Result<(), ConfigError> {
    let check = |key: &str, value: f64, min: f64, max: f64, unit: &'static str| {
        check_range(file, key, value, (min, max), unit).map(|_| ())
    };
    // Every numeric value against its range, from the model's one table of keys, units and
    // ranges (the FMU declares its parameters from the same table).
    for param in crate::model::param_table::all() {
        check(param.key, (param.get)(p), param.min, param.max, param.unit)?;
    }
    let t = &p.tire;
    let b = &p.body;
    // The peak lateral force must be positive over the loads the car sees (up to 3x static).
    for fz_kn in [
        0.5,
        3.0 * p.static_wheel_load(0).max(p.static_wheel_load(1)) / 1000.0,
    ] {
        let d = (t.lateral_a[0] * fz_kn + t.lateral_a[1]) * fz_kn;
        check(
            "tire.lateral_a (peak D at the load range's ends)",
            d,
            1.0,
            1e6,
            "N",
        )?;
    }
    // Seats on the body: within a wheelbase and a track of the CG.
    let (ahead, behind) = (b.cg_to_front_axle_m, b.cg_to_rear_axle_m);
    let half = p.front.half_track_m.max(p.rear.half_track_m);
    for (k, seat) in p.seats.iter().enumerate() {
        let key = |what: &str| format!("seats[{k}].{what} (\"{}\")", seat.name);
        check(&key("x_m"), seat.x_m, -behind, ahead, "m")?;
        check(&key("y_m"), seat.y_m, -half, half, "m")?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::PAPER_VEHICLE_TOML;

    #[test]
    fn the_shipped_file_is_valid() {
        assert_eq!(
            parse_vehicle("vehicle.toml", PAPER_VEHICLE_TOML).unwrap(),
            VehicleParams::paper()
        );
    }

    #[test]
    fn an_out_of_range_value_names_file_key_and_range() {
        let text = PAPER_VEHICLE_TOML.replace("spring_npm = 30000.0", "spring_npm = -5.0");
        let e = parse_vehicle("my.toml", &text).unwrap_err().to_string();
        assert_eq!(
            e,
            "my.toml: `front.spring_npm` = -5 is outside the allowed range [1000, 10000000] N/m"
        );
    }

    #[test]
    fn unknown_and_missing_keys_are_errors() {
        let text = PAPER_VEHICLE_TOML.replace("gravity_mps2", "gravity");
        let e = parse_vehicle("my.toml", &text).unwrap_err().to_string();
        assert!(e.starts_with("my.toml:") && e.contains("gravity"), "{e}");
        let e = load_vehicle("/no/such/file.toml").unwrap_err().to_string();
        assert!(e.contains("/no/such/file.toml"), "{e}");
    }

    #[test]
    fn a_vehicle_rk4_cannot_step_is_refused_with_its_mode() {
        // Every value in range, the wheel hopping at 500 Hz.
        let text = PAPER_VEHICLE_TOML
            .replacen("unsprung_mass_kg = 50.0", "unsprung_mass_kg = 1.0", 1)
            .replacen("tire_vertical_npm = 158300.0", "tire_vertical_npm = 1e7", 1);
        let p = parse_vehicle("hostile.toml", &text).unwrap();
        let e = check_steppable("hostile.toml", &p, 1e-3)
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("hostile.toml: RK4 cannot step")
                && (e.contains("front wheel hop") || e.contains("front axle tramp"))
                && e.contains("Hz")
                && e.contains("at most dt ="),
            "{e}"
        );
        // A small enough step is accepted, and so are the shipped vehicles at 1 ms.
        check_steppable("hostile.toml", &p, 2e-4).unwrap();
        check_steppable("vehicle.toml", &VehicleParams::paper(), 1e-3).unwrap();
        check_steppable("vehicle-physical.toml", &VehicleParams::physical(), 1e-3).unwrap();
    }

    #[test]
    fn the_physical_file_is_valid() {
        let p =
            parse_vehicle("vehicle-physical.toml", crate::model::PHYSICAL_VEHICLE_TOML).unwrap();
        assert_eq!(p, VehicleParams::physical());
        assert_eq!(
            p.stabilizer_bar.travel,
            crate::model::BarTravel::SuspensionRelative
        );
    }

    #[test]
    fn a_bad_travel_reading_is_rejected() {
        let text = PAPER_VEHICLE_TOML.replace("\"left_right_difference\"", "\"both\"");
        let e = parse_vehicle("my.toml", &text).unwrap_err().to_string();
        assert!(
            e.contains("left_right_difference")
                && e.contains("per_wheel")
                && e.contains("suspension_relative"),
            "{e}"
        );
    }
}
