//! What the fake hardware could not accept.

use myoflow_fakehw::plant::PlantError;
use myoflow_fakehw::world::WorldConfigError;
use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum FakeHardwareError {
    #[error("scene {}: cannot read: {source}", .file.display())]
    SceneRead {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("scene {}: {message}", .file.display())]
    SceneParse { file: PathBuf, message: String },
    #[error("fake hardware: {0}")]
    Plant(#[from] PlantError),
    #[error("fake hardware: scene [world]: {0}")]
    World(#[from] WorldConfigError),
    #[error("fake hardware: robot '{robot}' has {got} {what}; the wire carries at most {max}")]
    TooLarge {
        robot: String,
        what: &'static str,
        got: usize,
        max: usize,
    },
    #[error(
        "fake hardware: motor command (seq {seq}) carries {got} muscles, the robot has {expected}; \
         ignored, the boards keep their previous targets"
    )]
    Command { seq: u64, got: u32, expected: usize },
}
