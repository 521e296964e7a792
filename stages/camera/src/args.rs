//! The stage binary's command line, in the library so that the supervisor's in-process
//! mode parses a pipeline file's arguments exactly as the process would.

use crate::{Device, SourceConfig};
use clap::{Parser, ValueEnum};
use myoflow_runtime::{Schedule, StageArgs};
use std::path::PathBuf;
use std::time::Duration;

/// The stage's schedule unless its arguments set one: 30 Hz, the head cameras'
/// frame rate.
pub const DEFAULT_SCHEDULE: Schedule = Schedule::Periodic {
    period: Duration::from_nanos(33_333_333),
};

#[derive(Clone, Copy, ValueEnum)]
pub enum Source {
    Fake,
    V4l2,
    File,
}

#[derive(Parser)]
#[command(about = "Camera stage: stereo frames into shared memory")]
pub struct Args {
    #[command(flatten)]
    pub stage: StageArgs,
    #[arg(long, value_enum)]
    pub source: Source,
    /// fake: robot description (racket size).
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// fake: the stereo calibration to render with.
    #[arg(long)]
    pub calibration: Option<PathBuf>,
    /// fake: pixel-noise seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// fake: blur the racket along its image velocity.
    #[arg(long)]
    pub motion_blur: bool,
    /// v4l2: device path or index; file: video or image sequence (e.g. dir/left_%04d.png).
    #[arg(long)]
    pub left: Option<String>,
    #[arg(long)]
    pub right: Option<String>,
    /// file: start again at the end.
    #[arg(long = "loop")]
    pub loop_: bool,
}

/// An argument combination that names no usable source.
#[derive(Debug, thiserror::Error)]
#[error("camera arguments: {0}")]
pub struct ArgsError(pub String);

fn device(s: &str) -> Device {
    s.parse()
        .map(Device::Index)
        .unwrap_or_else(|_| Device::Path(s.into()))
}

impl Args {
    /// The source these arguments describe.
    pub fn source_config(&self) -> Result<SourceConfig, ArgsError> {
        let need = |v: &Option<String>, name: &str| {
            v.clone()
                .ok_or_else(|| ArgsError(format!("--source needs --{name}")))
        };
        Ok(match self.source {
            Source::Fake => SourceConfig::Fake {
                calibration: self
                    .calibration
                    .clone()
                    .ok_or_else(|| ArgsError("--source fake needs --calibration".into()))?,
                robot: self
                    .robot
                    .clone()
                    .ok_or_else(|| ArgsError("--source fake needs --robot".into()))?,
                seed: self.seed,
                motion_blur: self.motion_blur,
            },
            Source::V4l2 => SourceConfig::V4l2 {
                left: device(&need(&self.left, "left")?),
                right: device(&need(&self.right, "right")?),
            },
            Source::File => SourceConfig::File {
                left: need(&self.left, "left")?.into(),
                right: need(&self.right, "right")?.into(),
                loop_: self.loop_,
            },
        })
    }
}
