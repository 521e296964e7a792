//! The scene file: `[world]` (shuttle, launch) and optional `[plant]` tuning, as
//! `myoflow sim` reads it (config/scenes/badminton.toml).

use crate::FakeHardwareError;
use myoflow_fakehw::plant::PlantConfig;
use myoflow_fakehw::world::WorldConfig;
use serde::Deserialize;
use std::path::Path;

/// Everything the fake hardware is configured with besides the robot; every field optional.
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    #[serde(default)]
    pub world: WorldConfig,
    #[serde(default)]
    pub plant: PlantConfig,
}

impl SceneFile {
    /// Reads and parses a scene file; errors name it.
    pub fn load(path: &Path) -> Result<Self, FakeHardwareError> {
        let text =
            std::fs::read_to_string(path).map_err(|source| FakeHardwareError::SceneRead {
                file: path.to_owned(),
                source,
            })?;
        Self::from_toml_str(&text, path)
    }

    /// Parses scene text; `file` names it in errors. Values are checked when the fake
    /// hardware is built from it.
    pub fn from_toml_str(text: &str, file: &Path) -> Result<Self, FakeHardwareError> {
        toml::from_str(text).map_err(|e| {
            let place = e
                .span()
                .map(|s| {
                    format!(
                        "line {}: ",
                        text[..s.start.min(text.len())].matches('\n').count() + 1
                    )
                })
                .unwrap_or_default();
            FakeHardwareError::SceneParse {
                file: file.to_owned(),
                message: format!("{place}{}", e.message().trim()),
            }
        })
    }
}
