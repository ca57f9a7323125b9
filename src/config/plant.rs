//! `hil-config/plant.toml`: how the plant runs.

use super::{ConfigError, check_range};
use crate::bus::BusProfile;
use crate::model::BarMode;
use crate::model::limits::{LOOP_PERIOD_S, Limit, SPEED_KMH};
use crate::model::{Vehicle, VehicleParams};
use crate::plant::Plant;
use crate::plant::{DEFAULT_MAX_CATCH_UP_S, OverrunSetting, PlantSettings, SteerFallback};
use serde::Deserialize;
use std::path::Path;
use std::sync::Arc;

/// The plant settings file shipped with rollplant.
pub const PLANT_TOML: &str = include_str!("../../hil-config/plant.toml");

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    #[serde(rename = "loop")]
    loop_: Loop,
    start: Start,
    commands: Commands,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Loop {
    period_s: f64,
    #[serde(default)]
    overrun: OverrunKind,
    #[serde(default = "default_max_catch_up_s")]
    max_catch_up_s: f64,
}

#[derive(Deserialize, Default, Clone, Copy)]
#[serde(rename_all = "snake_case")]
enum OverrunKind {
    #[default]
    CatchUp,
    Skip,
}

fn default_max_catch_up_s() -> f64 {
    DEFAULT_MAX_CATCH_UP_S
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Start {
    speed_kmh: f64,
    bar: BarMode,
    hold_speed: bool,
    /// The road file, relative to the settings file's folder (none: flat and dry).
    #[serde(default)]
    road: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Commands {
    fallback: Fallback,
}

#[derive(Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
enum Fallback {
    HoldLast,
    RampToZero { rate_dps: f64 },
}

/// Reads and validates a plant settings file; `None` reads the shipped one.
pub fn load_plant(path: Option<&str>) -> Result<PlantSettings, ConfigError> {
    match path {
        None => parse_plant("hil-config/plant.toml", PLANT_TOML),
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
                file: path.to_string(),
                source,
            })?;
            parse_plant(path, &text)
        }
    }
}

/// Parses and validates plant settings; `file` names the source in errors.
pub fn parse_plant(file: &str, text: &str) -> Result<PlantSettings, ConfigError> {
    let f: File = toml::from_str(text).map_err(|source| ConfigError::Parse {
        file: file.to_string(),
        source,
    })?;
    let check = |key: &str, value: f64, min: f64, max: f64, unit: &'static str| {
        check_range(file, key, value, (min, max), unit)
    };
    let within = |key: &str, value: f64, l: Limit| check(key, value, l.min, l.max, l.unit);
    let dt = within("loop.period_s", f.loop_.period_s, LOOP_PERIOD_S)?;
    let max_catch_up_s = check(
        "loop.max_catch_up_s",
        f.loop_.max_catch_up_s,
        0.0,
        10.0,
        "s",
    )?;
    let overrun = match f.loop_.overrun {
        OverrunKind::CatchUp => OverrunSetting::CatchUp {
            max_s: max_catch_up_s,
        },
        OverrunKind::Skip => OverrunSetting::Skip,
    };
    let speed_kmh = within("start.speed_kmh", f.start.speed_kmh, SPEED_KMH)?;
    let steer_fallback = match f.commands.fallback {
        Fallback::HoldLast => SteerFallback::HoldLast,
        Fallback::RampToZero { rate_dps } => SteerFallback::RampToZero {
            rate: check("commands.fallback.rate_dps", rate_dps, 0.1, 1000.0, "deg/s")?.to_radians(),
        },
    };
    Ok(PlantSettings {
        dt,
        speed: speed_kmh / 3.6,
        bar_mode: f.start.bar,
        hold_speed: f.start.hold_speed,
        steer_fallback,
        overrun,
    })
}

/// The road a settings file names in `[start] road` (`None`: the shipped file, which names
/// none), as a path relative to the working folder: the file's `road` is relative to the
/// settings file's own folder.
pub fn plant_road(config: Option<&str>) -> Result<Option<String>, ConfigError> {
    let Some(path) = config else {
        let f: File = toml::from_str(PLANT_TOML).map_err(|source| ConfigError::Parse {
            file: "hil-config/plant.toml".into(),
            source,
        })?;
        return Ok(f
            .start
            .road
            .map(|r| Path::new("hil-config").join(r).display().to_string()));
    };
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        file: path.to_string(),
        source,
    })?;
    let f: File = toml::from_str(&text).map_err(|source| ConfigError::Parse {
        file: path.to_string(),
        source,
    })?;
    let folder = Path::new(path).parent().unwrap_or(Path::new(""));
    Ok(f.start.road.map(|r| folder.join(r).display().to_string()))
}

/// The plant of a settings file (`None`: the shipped one) and a vehicle file (`None`: the
/// paper's car) on a road file (`None`: the settings file's `[start] road`, else flat and dry), speaking `profile`, with the speed (km/h) and bar asked for on the command line
/// in place of the file's.
pub fn plant_from(
    profile: Arc<BusProfile>,
    config: Option<&str>,
    vehicle: Option<&str>,
    road: Option<&str>,
    speed_kmh: Option<f64>,
    bar: Option<BarMode>,
) -> anyhow::Result<Plant> {
    let mut settings = load_plant(config)?;
    if let Some(v) = speed_kmh {
        settings.speed = SPEED_KMH
            .check(v)
            .map_err(|e| anyhow::anyhow!("--speed-kmh {e}"))?
            / 3.6;
    }
    if let Some(b) = bar {
        settings.bar_mode = b;
    }
    let params = match vehicle {
        Some(path) => super::load_vehicle_for_step(path, settings.dt)?,
        None => VehicleParams::paper(),
    };
    let mut vehicle = Vehicle::new(params);
    let road = match road {
        Some(path) => Some(path.to_owned()),
        None => plant_road(config)?,
    };
    if let Some(path) = road {
        vehicle = vehicle.with_road(super::load_road(&path)?.table);
    }
    Ok(Plant::new(vehicle, profile, settings))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_file_is_valid() {
        let s = load_plant(None).unwrap();
        assert_eq!(s.dt, 0.001);
        assert_eq!(
            s.steer_fallback,
            SteerFallback::RampToZero {
                rate: 20f64.to_radians()
            }
        );
        assert_eq!(s.bar_mode, BarMode::Passive);
        assert_eq!(s.overrun, OverrunSetting::CatchUp { max_s: 0.05 });
    }

    #[test]
    fn overrun_policy_and_bound_are_read_and_checked() {
        let skip = PLANT_TOML.replace("overrun = \"catch_up\"", "overrun = \"skip\"");
        assert_ne!(skip, PLANT_TOML, "the shipped file names the policy");
        assert_eq!(
            parse_plant("p.toml", &skip).unwrap().overrun,
            OverrunSetting::Skip
        );
        let bound = PLANT_TOML.replace("max_catch_up_s = 0.05", "max_catch_up_s = 0.2");
        assert_ne!(bound, PLANT_TOML);
        assert_eq!(
            parse_plant("p.toml", &bound).unwrap().overrun,
            OverrunSetting::CatchUp { max_s: 0.2 }
        );
        let e = parse_plant(
            "p.toml",
            &PLANT_TOML.replace("max_catch_up_s = 0.05", "max_catch_up_s = -1.0"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("loop.max_catch_up_s"), "{e}");
        let bad = PLANT_TOML.replace("overrun = \"catch_up\"", "overrun = \"burst\"");
        assert!(parse_plant("p.toml", &bad).is_err());
        // Without the keys: catch up 50 ms.
        let old = "[loop]\nperiod_s = 0.001\n[start]\nspeed_kmh = 60.0\nbar = \"passive\"\n\
                   hold_speed = true\n[commands]\nfallback = { kind = \"hold_last\" }\n";
        assert_eq!(
            parse_plant("p.toml", old).unwrap().overrun,
            OverrunSetting::CatchUp { max_s: 0.05 }
        );
    }

    #[test]
    fn out_of_range_values_name_the_key() {
        let text = PLANT_TOML.replace("period_s = 0.001", "period_s = 0.0");
        let e = parse_plant("p.toml", &text).unwrap_err().to_string();
        assert_eq!(
            e,
            "p.toml: `loop.period_s` = 0 is outside the allowed range [0.0001, 0.01] s"
        );
        let text = PLANT_TOML.replace("rate_dps = 20.0", "rate_dps = -1.0");
        let e = parse_plant("p.toml", &text).unwrap_err().to_string();
        assert!(e.contains("commands.fallback.rate_dps"), "{e}");
        let text = PLANT_TOML.replace("bar = \"passive\"", "bar = \"soft\"");
        assert!(parse_plant("p.toml", &text).is_err());
    }

    #[test]
    fn a_settings_file_can_name_the_road_relative_to_its_folder() {
        assert_eq!(plant_road(None).unwrap(), None, "the shipped file: flat");
        let dir = std::env::temp_dir().join(format!("rollplant-plant-road-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("roads")).unwrap();
        std::fs::write(
            dir.join("roads/bump.toml"),
            "[[section]]\nsurface = \"bump\"\nlength_m = 0.5\nheight_m = 0.05\n",
        )
        .unwrap();
        let with_road = PLANT_TOML.replace(
            "hold_speed = true ",
            "road = \"roads/bump.toml\"\nhold_speed = true ",
        );
        assert_ne!(with_road, PLANT_TOML);
        let file = dir.join("plant.toml");
        std::fs::write(&file, with_road).unwrap();
        let file = file.to_str().unwrap();
        let road = plant_road(Some(file)).unwrap().expect("the file's road");
        assert_eq!(Path::new(&road), dir.join("roads/bump.toml"));
        let profile = Arc::new(BusProfile::embedded().unwrap());
        let on_it = plant_from(Arc::clone(&profile), Some(file), None, None, None, None).unwrap();
        assert!(on_it.vehicle().road().is_some());
        // The command line's road wins: the flat one is no road.
        let flat = plant_from(
            profile,
            Some(file),
            None,
            Some("hil-config/roads/flat.toml"),
            None,
            None,
        )
        .unwrap();
        assert!(flat.vehicle().road().is_none());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
