//! Loading and validating `hil-config/` files: parse, then check every value, then hand it to the
//! subsystem that owns its settings type ([`crate::plant::PlantSettings`],
//! [`crate::ecu::PidSettings`], [`crate::model::VehicleParams`]).
//!
//! Errors name the file, the key and the allowed range.

mod ecu;
mod plant;
mod road;
mod vehicle;

pub use ecu::{ECU_TOML, load_ecu, parse_ecu};
pub use plant::{PLANT_TOML, load_plant, parse_plant, plant_from, plant_road};
pub use road::{FLAT_ROAD_TOML, Road, load_road, road_with_seed};
pub use vehicle::{
    check_steppable, load_vehicle, load_vehicle_for_step, parse_vehicle, validate_vehicle,
};

/// A configuration file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read {file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not valid TOML or does not have the expected keys.
    #[error("{file}: {source}")]
    Parse {
        /// The file.
        file: String,
        /// The parser's message (it names the key and line).
        source: toml::de::Error,
    },
    /// A value is outside its allowed range.
    #[error("{file}: `{key}` = {value} is outside the allowed range [{min}, {max}] {unit}")]
    Range {
        /// The file.
        file: String,
        /// Dotted key, e.g. `front.spring_npm`.
        key: String,
        /// The value found.
        value: f64,
        /// Smallest allowed value.
        min: f64,
        /// Largest allowed value.
        max: f64,
        /// Unit of the value.
        unit: &'static str,
    },
    /// Every value is in range, but RK4 cannot step the vehicle stably at the step asked for.
    #[error(
        "{file}: RK4 cannot step this vehicle stably at dt = {dt_s} s: {at} its {mode} mode \
({frequency_hz:.1} Hz, damping ratio {damping_ratio:.3}) allows at most dt = {stable_step_s:.3e} s \
(use a smaller --dt, or check the masses, inertias and stiffnesses)"
    )]
    Unsteppable {
        /// The file.
        file: String,
        /// Where: "at rest" or "driving straight at N km/h".
        at: String,
        /// The mode that limits the step.
        mode: &'static str,
        /// Its natural frequency, Hz.
        frequency_hz: f64,
        /// Its damping ratio.
        damping_ratio: f64,
        /// The largest stable step, s.
        stable_step_s: f64,
        /// The step asked for, s.
        dt_s: f64,
    },
    /// The file's content cannot be used (the reason names the place in it).
    #[error("{file}: {reason}")]
    Invalid {
        /// The file.
        file: String,
        /// What is wrong, and where.
        reason: String,
    },
    /// The modes at rest could not be computed (the linearised model is not finite).
    #[error(
        "{file}: the vehicle's modes at rest could not be computed (its linearisation is not finite)"
    )]
    NoModes {
        /// The file.
        file: String,
    },
}

/// `value` if it is finite and within `[min, max]`, else the error naming file, key and range.
pub(crate) fn check_range(
    file: &str,
    key: &str,
    value: f64,
    (min, max): (f64, f64),
    unit: &'static str,
) -> Result<f64, ConfigError> {
    if value.is_finite() && (min..=max).contains(&value) {
        Ok(value)
    } else {
        Err(ConfigError::Range {
            file: file.to_string(),
            key: key.to_string(),
            value,
            min,
            max,
            unit,
        })
    }
}
