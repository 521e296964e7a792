//! The stage binary's command line, in the library so that the supervisor's in-process
//! mode parses a pipeline file's arguments exactly as the process would.

use clap::Parser;
use myoflow_runtime::{Schedule, StageArgs};
use std::path::PathBuf;

/// The stage's schedule unless its arguments set one: woken by each stereo frame.
pub const DEFAULT_SCHEDULE: Schedule = Schedule::Event;

#[derive(Parser)]
#[command(about = "Triangulation: ArUco racket and shuttle in 3D from the stereo frames")]
pub struct Args {
    #[command(flatten)]
    pub stage: StageArgs,
    /// Robot description (racket and marker geometry).
    #[arg(long)]
    pub robot: PathBuf,
    /// Stereo calibration (OpenCV FileStorage YAML).
    #[arg(long)]
    pub calibration: PathBuf,
}
