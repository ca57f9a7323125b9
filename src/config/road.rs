//! `hil-config/roads/*.toml` (and measured `*.csv` roads): the road under the wheels.

use super::ConfigError;
use crate::road::{Built, Measured, RoadSpec, RoadTable};
use std::path::Path;
use std::sync::Arc;

/// The shipped flat road, the paper's case (and the default).
pub const FLAT_ROAD_TOML: &str = include_str!("../../hil-config/roads/flat.toml");

/// A loaded road: its file's description and the table the model samples.
#[derive(Debug, Clone)]
pub struct Road {
    /// The file it came from.
    pub file: String,
    /// The parsed file (a measured CSV road is one `measured` section).
    pub spec: RoadSpec,
    /// The sampled road.
    pub table: Arc<RoadTable>,
    /// Each section as built: where it lies along the path, and an ISO 8608 section's
    /// generator with its defaults filled in.
    pub sections: Vec<Built>,
}

/// Reads and builds a road file: TOML sections, or a CSV measured road
/// (`s_m, z_left_m, z_right_m[, mu_left, mu_right]`) taken as one section. A measured
/// section's `file` is relative to the road file's folder.
pub fn load_road(path: &str) -> Result<Road, ConfigError> {
    let read = |file: &Path| {
        std::fs::read_to_string(file).map_err(|source| ConfigError::Io {
            file: file.display().to_string(),
            source,
        })
    };
    let folder = Path::new(path).parent().unwrap_or(Path::new("."));
    let spec = if path.ends_with(".csv") {
        let name = Path::new(path)
            .file_name()
            .map_or(path.into(), |n| n.to_string_lossy());
        RoadSpec {
            description: format!("measured road {name}"),
            sample_m: 0.02,
            sections: vec![crate::road::Section {
                surface: "measured".into(),
                file: Some(name.into_owned()),
                ..Default::default()
            }],
        }
    } else {
        RoadSpec::parse(&read(Path::new(path))?).map_err(|e| ConfigError::Invalid {
            file: path.into(),
            reason: e.to_string(),
        })?
    };
    let measured = |file: &str| {
        let text = std::fs::read_to_string(folder.join(file)).map_err(|e| e.to_string())?;
        Measured::parse_csv(&text)
    };
    let (table, sections) = spec
        .build_sections(&measured)
        .map_err(|e| ConfigError::Invalid {
            file: path.into(),
            reason: e.to_string(),
        })?;
    Ok(Road {
        file: path.into(),
        spec,
        table: Arc::new(table),
        sections,
    })
}

/// `road` with every ISO 8608 section seeded `seed` (a variant's road), rebuilt; a measured
/// section is read again from the road file's folder.
pub fn road_with_seed(road: &Road, seed: u64) -> Result<Road, ConfigError> {
    let mut spec = road.spec.clone();
    for s in spec.sections.iter_mut().filter(|s| s.surface == "iso8608") {
        s.seed = Some(seed);
    }
    let folder = Path::new(&road.file).parent().unwrap_or(Path::new("."));
    let measured = |file: &str| {
        let text = std::fs::read_to_string(folder.join(file)).map_err(|e| e.to_string())?;
        Measured::parse_csv(&text)
    };
    let (table, sections) = spec
        .build_sections(&measured)
        .map_err(|e| ConfigError::Invalid {
            file: road.file.clone(),
            reason: e.to_string(),
        })?;
    Ok(Road {
        file: road.file.clone(),
        spec,
        table: Arc::new(table),
        sections,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_flat_road_is_flat() {
        let spec = RoadSpec::parse(FLAT_ROAD_TOML).unwrap();
        assert!(spec.build(&|_| Err("no files".into())).unwrap().is_flat());
    }
}
