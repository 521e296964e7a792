//! The camera section of a pipeline file.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::PathBuf;

/// Which source the camera stage runs, as written in the pipeline file:
///
/// ```toml
/// source = "fake"
/// calibration = "config/cameras/kengoro-head.yaml"
/// robot = "config/robots/kengoro-right-arm.toml"
/// seed = 1
/// ```
///
/// `source = "v4l2"` takes `left`/`right` devices (`"/dev/video0"` or an index `0`);
/// `source = "file"` takes `left`/`right` recordings (a video, or an image sequence such as
/// `"rec/left_%04d.png"`) and `loop = true|false`. Relative paths are taken from the
/// working directory of the stage process.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "source", rename_all = "lowercase", deny_unknown_fields)]
pub enum SourceConfig {
    /// Render the fake world.
    Fake {
        /// Stereo calibration the renderer projects with (what triangulation must load too).
        calibration: PathBuf,
        /// Robot description; the racket head's semi-axes come from it.
        robot: PathBuf,
        /// Seed of the sensor noise: the same seed and world states render the same bytes.
        #[serde(default = "default_seed")]
        seed: u64,
        /// Blur the racket along its image motion over the exposure, as a real camera would
        /// in the fast phase of a swing. Off by default (sharp frames, like the ground truth).
        #[serde(default)]
        motion_blur: bool,
    },
    /// The robot's two eye cameras.
    V4l2 { left: Device, right: Device },
    /// Recorded stereo footage.
    File {
        left: PathBuf,
        right: PathBuf,
        /// Start again at the first frame after the last one instead of ending.
        #[serde(rename = "loop", default)]
        loop_: bool,
    },
}

fn default_seed() -> u64 {
    1
}

/// A V4L2 camera: a device path or an index (`/dev/videoN`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Device {
    Index(u32),
    Path(PathBuf),
}

impl fmt::Display for Device {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Device::Index(i) => write!(f, "/dev/video{i} (index {i})"),
            Device::Path(p) => write!(f, "{}", p.display()),
        }
    }
}
