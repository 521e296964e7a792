//! The stage binary's command line, in the library so that the supervisor's in-process
//! mode parses a pipeline file's arguments exactly as the process would.

use clap::Parser;
use myoflow_runtime::{Schedule, StageArgs};
use std::path::PathBuf;
use std::time::Duration;

/// The stage's schedule unless its arguments set one: 1 kHz, the plant stepping with
/// the motor loop.
pub const DEFAULT_SCHEDULE: Schedule = Schedule::Periodic {
    period: Duration::from_millis(1),
};

#[derive(Parser)]
#[command(about = "Fake hardware: simulated arm and badminton world over iceoryx2")]
pub struct Args {
    #[command(flatten)]
    pub stage: StageArgs,
    #[arg(long)]
    pub robot: PathBuf,
    #[arg(long)]
    pub scene: PathBuf,
    /// The motion whose first pose the arm starts settled at.
    #[arg(long)]
    pub motion: PathBuf,
    /// Sensor-noise seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The robot's identity: the seed of the plant's tendon-path errors, in place of the
    /// scene's `[plant.errors] seed` (default: the scene's, the shipped robot unless it
    /// sets one). Kept apart from `--seed` so that noise and body vary independently.
    #[arg(long)]
    pub identity: Option<u64>,
    /// `true`: the ideal robot, whose tendon paths and wire zeros are the model's (no path
    /// error at all, whatever the scene and `--identity` say). What a motion needs of the
    /// muscles on it is the floor under what a modifier can remove on any robot.
    #[arg(long)]
    pub ideal_robot: Option<bool>,
}

impl Args {
    /// The scene file with `--identity` applied: what the stage binary and the supervisor's
    /// in-process mode both build the fake hardware from.
    pub fn scene(&self) -> Result<crate::SceneFile, crate::FakeHardwareError> {
        let mut scene = crate::SceneFile::load(&self.scene)?;
        if let Some(identity) = self.identity {
            scene.plant = scene.plant.with_identity(identity);
        }
        if self.ideal_robot == Some(true) {
            scene.plant.errors = myoflow_fakehw::plant::PathErrorConfig::none();
        }
        Ok(scene)
    }
}
