//! Every numeric value of a vehicle file with its key, unit, allowed range and description: the
//! one table the vehicle-file loader checks ranges against (`rollplant::config::validate_vehicle`)
//! and the FMU (`crates/rollplant-fmu`) declares its parameters from (names, units, start values
//! from the default vehicle file, descriptions). Where each default value comes from is written
//! beside it in `hil-config/vehicle.toml`.

use super::params::VehicleParams;

/// One numeric value of the vehicle file.
#[derive(Debug, Clone, Copy)]
pub struct Parameter {
    /// Its key in the file, `section.name` (`tire.lateral_a[0]` for an array element, 0-based).
    pub key: &'static str,
    /// Its unit in the file, as the loader's range errors print it ("kg m^2", "N/m"; empty for
    /// dimensionless values and the tyre coefficients, whose units are the Magic Formula's).
    pub unit: &'static str,
    /// The smallest value the loader accepts, in `unit`.
    pub min: f64,
    /// The largest value the loader accepts, in `unit`.
    pub max: f64,
    /// What it is.
    pub description: &'static str,
    /// Reads it from a parameter set, in `unit`.
    pub get: fn(&VehicleParams) -> f64,
    /// Writes it into a parameter set, from a value in `unit`.
    pub set: fn(&mut VehicleParams, f64),
}

impl Parameter {
    /// The parameter of `key`, if there is one.
    pub fn find(key: &str) -> Option<&'static Parameter> {
        PARAMETERS.iter().find(|p| p.key == key)
    }
}

macro_rules! table {
    ($($sec:ident . $field:ident $([$i:literal])? : $unit:literal, $min:expr, $max:expr, $desc:literal;)*) => {
        /// Every numeric vehicle-file value, in the file's order.
        pub const PARAMETERS: &[Parameter] = &[$(
            Parameter {
                key: concat!(stringify!($sec), ".", stringify!($field) $(, "[", stringify!($i), "]")?),
                unit: $unit,
                min: $min,
                max: $max,
                description: $desc,
                get: |p: &VehicleParams| p.$sec.$field $([$i])?,
                set: |p: &mut VehicleParams, v: f64| p.$sec.$field $([$i])? = v,
            },
        )*];
    };
}

// The body's rollover angle is held in radians but written in degrees in the file: its own entry.
const ROLLOVER: Parameter = Parameter {
    key: "body.rollover_roll_deg",
    unit: "deg",
    min: 5.0,
    max: 90.0,
    description: "Roll angle past which the car has rolled over (the plant faults and freezes, simulate stops)",
    get: |p| p.body.rollover_roll_rad.to_degrees(),
    set: |p, v| p.body.rollover_roll_rad = v.to_radians(),
};

table! {
    body.sprung_mass_kg: "kg", 100.0, 50_000.0, "Sprung mass m";
    body.roll_inertia_kgm2: "kg m^2", 10.0, 1e6, "Roll moment of inertia Ix about the body x axis through the CG";
    body.pitch_inertia_kgm2: "kg m^2", 10.0, 1e6, "Pitch moment of inertia Iy";
    body.yaw_inertia_kgm2: "kg m^2", 10.0, 1e6, "Yaw moment of inertia Iz";
    body.cg_to_front_axle_m: "m", 0.1, 10.0, "Distance from the CG to the front axle l1";
    body.cg_to_rear_axle_m: "m", 0.1, 10.0, "Distance from the CG to the rear axle l2";
    body.cg_to_roll_axis_m: "m", 0.0, 3.0, "Height of the CG above the roll axis h_phi";
    body.cg_to_pitch_axis_m: "m", 0.0, 3.0, "Height of the CG above the pitch axis h_theta";
    body.gravity_mps2: "m/s^2", 9.7, 9.9, "Gravitational acceleration g";
    front.half_track_m: "m", 0.2, 2.0, "Front half track t_w, the lateral moment arm of each wheel";
    front.unsprung_mass_kg: "kg", 1.0, 1000.0, "Front unsprung mass per wheel";
    front.spring_npm: "N/m", 1e3, 1e7, "Front suspension spring rate per wheel K";
    front.damper_nspm: "N s/m", 0.0, 1e6, "Front suspension damping per wheel C";
    front.tire_vertical_npm: "N/m", 1e4, 1e7, "Front tire vertical stiffness KT";
    rear.half_track_m: "m", 0.2, 2.0, "Rear half track t_w, the lateral moment arm of each wheel";
    rear.unsprung_mass_kg: "kg", 1.0, 1000.0, "Rear unsprung mass per wheel";
    rear.spring_npm: "N/m", 1e3, 1e7, "Rear suspension spring rate per wheel K";
    rear.damper_nspm: "N s/m", 0.0, 1e6, "Rear suspension damping per wheel C";
    rear.tire_vertical_npm: "N/m", 1e4, 1e7, "Rear tire vertical stiffness KT";
    stabilizer_bar.a_m: "m", 0.01, 2.0, "Bar dimension a of eq. (3)";
    stabilizer_bar.b_m: "m", 0.01, 2.0, "Bar dimension b of eq. (3)";
    stabilizer_bar.c_m: "m", 0.01, 2.0, "Bar dimension c (lever arm) of eq. (3)";
    stabilizer_bar.d_m: "m", 0.01, 2.0, "Bar dimension d of eq. (3)";
    stabilizer_bar.torsional_stiffness_nm2: "N m^2", 10.0, 1e7, "Bar torsional stiffness GJp";
    stabilizer_bar.bending_stiffness_nm2: "N m^2", 10.0, 1e7, "Bar bending stiffness EJx";
    stabilizer_bar.motion_ratio: "", 0.05, 1.0, "Bar-end travel per unit wheel travel (the wheel sees motion_ratio^2 times the bar-end stiffness)";
    active_bar.torque_limit_nm: "N m", 0.0, 20_000.0, "Largest torque the active-bar actuator delivers per axle";
    active_bar.time_constant_s: "s", 0.002, 1.0, "First-order lag of the active-bar actuator from command to delivered torque";
    tire.lateral_c: "", 0.5, 3.0, "Magic Formula lateral shape factor C";
    tire.lateral_a[0]: "", -1e5, 1e5, "Magic Formula lateral a1 (Fz in kN, slip angle in deg, force in N)";
    tire.lateral_a[1]: "", -1e5, 1e5, "Magic Formula lateral a2";
    tire.lateral_a[2]: "", -1e5, 1e5, "Magic Formula lateral a3";
    tire.lateral_a[3]: "", -1e5, 1e5, "Magic Formula lateral a4";
    tire.lateral_a[4]: "", -1e5, 1e5, "Magic Formula lateral a5";
    tire.lateral_a[5]: "", -1e5, 1e5, "Magic Formula lateral a6";
    tire.lateral_a[6]: "", -1e5, 1e5, "Magic Formula lateral a7";
    tire.lateral_a[7]: "", -1e5, 1e5, "Magic Formula lateral a8";
    tire.lateral_a[8]: "", -1e5, 1e5, "Magic Formula lateral a9 (camber, unused at zero camber)";
    tire.lateral_a[9]: "", -1e5, 1e5, "Magic Formula lateral a10 (camber, unused at zero camber)";
    tire.lateral_a[10]: "", -1e5, 1e5, "Magic Formula lateral a11 (camber, unused at zero camber)";
    tire.lateral_a[11]: "", -1e5, 1e5, "Magic Formula lateral a12 (camber, unused at zero camber)";
    tire.lateral_a[12]: "", -1e5, 1e5, "Magic Formula lateral a13 (camber, unused at zero camber)";
    tire.aligning_c: "", 0.5, 3.0, "Magic Formula aligning moment shape factor C";
    tire.aligning_c_coeffs[0]: "", -1e5, 1e5, "Magic Formula aligning moment c1";
    tire.aligning_c_coeffs[1]: "", -1e5, 1e5, "Magic Formula aligning moment c2";
    tire.aligning_c_coeffs[2]: "", -1e5, 1e5, "Magic Formula aligning moment c3";
    tire.aligning_c_coeffs[3]: "", -1e5, 1e5, "Magic Formula aligning moment c4";
    tire.aligning_c_coeffs[4]: "", -1e5, 1e5, "Magic Formula aligning moment c5";
    tire.aligning_c_coeffs[5]: "", -1e5, 1e5, "Magic Formula aligning moment c6";
    tire.aligning_c_coeffs[6]: "", -1e5, 1e5, "Magic Formula aligning moment c7";
    tire.aligning_c_coeffs[7]: "", -1e5, 1e5, "Magic Formula aligning moment c8";
    tire.longitudinal_c: "", 0.5, 3.0, "Magic Formula longitudinal shape factor C";
    tire.longitudinal_b[0]: "", -1e5, 1e5, "Magic Formula longitudinal b1";
    tire.longitudinal_b[1]: "", -1e5, 1e5, "Magic Formula longitudinal b2";
    tire.longitudinal_b[2]: "", -1e5, 1e5, "Magic Formula longitudinal b3";
    tire.longitudinal_b[3]: "", -1e5, 1e5, "Magic Formula longitudinal b4";
    tire.longitudinal_b[4]: "", -1e5, 1e5, "Magic Formula longitudinal b5";
    tire.longitudinal_b[5]: "", -1e5, 1e5, "Magic Formula longitudinal b6";
    tire.longitudinal_b[6]: "", -1e5, 1e5, "Magic Formula longitudinal b7";
    tire.longitudinal_b[7]: "", -1e5, 1e5, "Magic Formula longitudinal b8";
    speed_hold.time_constant_s: "s", 0.01, 100.0, "Time constant of the ideal drive's approach to a new speed set-point";
    speed_hold.max_accel_mps2: "m/s^2", 0.0, 20.0, "Largest acceleration or deceleration of that approach";
}

/// [`PARAMETERS`] and the rollover angle: every numeric value of the file but the seats.
pub fn all() -> impl Iterator<Item = &'static Parameter> {
    PARAMETERS.iter().chain(std::iter::once(&ROLLOVER))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_key_is_unique_and_writes_only_its_own_value() {
        let base = VehicleParams::paper();
        let keys: Vec<_> = all().map(|p| p.key).collect();
        for (k, key) in keys.iter().enumerate() {
            assert!(!keys[..k].contains(key), "{key} twice");
        }
        for p in all() {
            let mut q = base.clone();
            let v = (p.get)(&q);
            (p.set)(&mut q, v + 1.0);
            assert_ne!(q, base, "{} writes nothing", p.key);
            assert!(((p.get)(&q) - (v + 1.0)).abs() < 1e-9, "{}", p.key);
            for other in all().filter(|o| o.key != p.key) {
                assert_eq!(
                    (other.get)(&q),
                    (other.get)(&base),
                    "{} moved {}",
                    p.key,
                    other.key
                );
            }
        }
    }

    #[test]
    fn the_table_covers_every_number_of_the_shipped_file() {
        // Every numeric leaf of hil-config/vehicle.toml outside [[seats]] has its entry.
        let file: toml::Table = toml::from_str(crate::model::PAPER_VEHICLE_TOML).unwrap();
        let mut leaves = Vec::new();
        for (sec, v) in &file {
            let Some(t) = v.as_table() else { continue };
            for (name, v) in t {
                match v {
                    toml::Value::Float(_) | toml::Value::Integer(_) => {
                        leaves.push(format!("{sec}.{name}"))
                    }
                    toml::Value::Array(a) => {
                        leaves.extend((0..a.len()).map(|i| format!("{sec}.{name}[{i}]")))
                    }
                    _ => {}
                }
            }
        }
        let mut keys: Vec<String> = all().map(|p| p.key.to_owned()).collect();
        leaves.sort();
        keys.sort();
        assert_eq!(leaves, keys);
        // And each default is in its own range.
        for p in all() {
            let v = (p.get)(&VehicleParams::paper());
            assert!((p.min..=p.max).contains(&v), "{} = {v}", p.key);
        }
    }
}
