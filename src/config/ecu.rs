//! `hil-config/ecu.toml`: the active stabilizer bar ECU's gains, limit and axle split.

use super::{ConfigError, check_range};
use crate::ecu::PidSettings;
use crate::model::limits::BAR_TORQUE_NM;
use serde::Deserialize;

/// The ECU settings file shipped with rollplant.
pub const ECU_TOML: &str = include_str!("../../hil-config/ecu.toml");

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    pid: Pid,
    limits: Limits,
    split: Split,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Pid {
    kp_nm_per_deg: f64,
    ki_nm_per_deg_s: f64,
    kd_nm_s_per_deg: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Limits {
    torque_nm: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Split {
    front_share: f64,
}

/// Reads and validates an ECU settings file; `None` reads the shipped one.
pub fn load_ecu(path: Option<&str>) -> Result<PidSettings, ConfigError> {
    match path {
        None => parse_ecu("hil-config/ecu.toml", ECU_TOML),
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
                file: path.to_string(),
                source,
            })?;
            parse_ecu(path, &text)
        }
    }
}

/// Parses and validates ECU settings; `file` names the source in errors.
pub fn parse_ecu(file: &str, text: &str) -> Result<PidSettings, ConfigError> {
    let f: File = toml::from_str(text).map_err(|source| ConfigError::Parse {
        file: file.to_string(),
        source,
    })?;
    let check = |key: &str, value: f64, min: f64, max: f64, unit: &'static str| {
        check_range(file, key, value, (min, max), unit)
    };
    let per_deg = 180.0 / std::f64::consts::PI;
    let p = &f.pid;
    Ok(PidSettings {
        kp: check("pid.kp_nm_per_deg", p.kp_nm_per_deg, 0.0, 1e5, "N m/deg")? * per_deg,
        ki: check(
            "pid.ki_nm_per_deg_s",
            p.ki_nm_per_deg_s,
            0.0,
            1e5,
            "N m/(deg s)",
        )? * per_deg,
        kd: check(
            "pid.kd_nm_s_per_deg",
            p.kd_nm_s_per_deg,
            0.0,
            1e4,
            "N m s/deg",
        )? * per_deg,
        // The bar torque command's range: a larger command would be rejected by the plant.
        torque_limit_nm: check(
            "limits.torque_nm",
            f.limits.torque_nm,
            0.0,
            BAR_TORQUE_NM.max,
            BAR_TORQUE_NM.unit,
        )?,
        front_share: check(
            "split.front_share",
            f.split.front_share,
            0.0,
            1.0,
            "of the total",
        )?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_file_is_valid_and_in_si_units() {
        let s = load_ecu(None).unwrap();
        assert!((s.kp - 600.0f64.to_degrees()).abs() < 1e-9);
        assert_eq!(s.torque_limit_nm, 3000.0);
        assert_eq!(s.front_share, 0.6);
    }

    #[test]
    fn out_of_range_values_name_the_key() {
        let text = ECU_TOML.replace("front_share = 0.6", "front_share = 1.5");
        let e = parse_ecu("e.toml", &text).unwrap_err().to_string();
        assert_eq!(
            e,
            "e.toml: `split.front_share` = 1.5 is outside the allowed range [0, 1] of the total"
        );
        let text = ECU_TOML.replace("torque_nm = 3000.0", "torque_nm = 5000.0");
        let e = parse_ecu("e.toml", &text).unwrap_err().to_string();
        assert!(
            e.contains("limits.torque_nm") && e.contains("[0, 3000] N m"),
            "{e}"
        );
        let text = ECU_TOML.replace("kd_nm_s_per_deg = 50.0", "kd_nm_s_per_deg = nan");
        assert!(parse_ecu("e.toml", &text).is_err());
        let text = ECU_TOML.replace("[split]", "[split]\nrear_share = 0.4");
        let e = parse_ecu("e.toml", &text).unwrap_err().to_string();
        assert!(e.contains("rear_share"), "{e}");
    }
}
