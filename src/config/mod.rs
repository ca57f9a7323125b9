//! Loading and validating `hil-config/` files: parse, then check every value, then use.
//!
//! Errors name the file, the key and the allowed range.

mod ecu;
mod plant;
mod vehicle;

pub use ecu::{ECU_TOML, PidSettings, load_ecu, parse_ecu};
pub use plant::{
    DEFAULT_MAX_CATCH_UP_S, OverrunSetting, PLANT_TOML, PlantSettings, SteerFallback, load_plant,
    parse_plant,
};
pub use vehicle::{load_vehicle, parse_vehicle, validate_vehicle};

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
