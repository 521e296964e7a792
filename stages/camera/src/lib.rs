//! Camera stage core: sources that write one stereo pair straight into a caller-provided
//! buffer (an iceoryx2 loaned `[u8]` sample in the stage binary) and fill its
//! [`FrameHeader`].
//!
//! The payload layout is fixed by the schema: the left image, then the right image, each
//! `height` rows of `stride` bytes, BGR8 ([`FrameLayout::EYES`]: 960x540, stride 2880).
//!
//! Sources ([`SourceConfig`], [`open`]):
//! - `FakeSource` (cargo feature `fake`, on by default): renders the latest fake
//!   [`WorldState`] with the fake hardware's `StereoRenderer` directly into the two halves
//!   of the buffer; no copy at all. The robot build leaves it out, and with it the simulator.
//! - [`V4l2Source`]: the two eye cameras through OpenCV at 1920x1080 MJPG 30 fps, each image
//!   thinned to 960x540 by taking every other pixel of every other row, as the paper does.
//! - [`FileSource`]: a pair of recorded videos or image sequences through the same
//!   VideoCapture path.
//!
//! Time is never read here: every capture gets the pipeline clock as `now_ns`. Errors are
//! values; a camera that disappears is reported and reopened after a back-off.

mod args;
mod config;
mod error;
#[cfg(feature = "fake")]
mod fake;
mod file;
mod frame;
mod stage;
mod thin;
mod v4l2;
mod video;

pub use args::*;
pub use config::{Device, SourceConfig};
pub use error::CameraError;
#[cfg(feature = "fake")]
pub use fake::{FakeSource, scene_from_world};
pub use file::FileSource;
pub use frame::{EYE_HEIGHT, EYE_STRIDE, EYE_WIDTH, FrameLayout, SENSOR_HEIGHT, SENSOR_WIDTH};
pub use stage::{CameraStage, CameraSummary, CameraTask};
pub use v4l2::{FIRST_RETRY_NS, MAX_RETRY_NS, V4l2Source};

use myoflow_schema::{FrameHeader, WorldState};

/// What a capture call produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CaptureStatus {
    /// A new stereo pair is in the buffer and the header is filled: publish it.
    Frame,
    /// Nothing to capture yet (the fake source has no world state): publish nothing.
    Waiting,
    /// A file source reached its end and does not loop: publish nothing, now or later.
    EndOfStream,
}

/// A stereo camera: writes one pair per call into a buffer it does not own.
pub trait FrameSource: Send {
    /// Size of the images this source writes; the buffer must hold
    /// [`FrameLayout::frame_bytes`] bytes.
    fn layout(&self) -> FrameLayout;

    /// Whether the source renders [`WorldState`]s (only the fake source does), i.e. whether
    /// the stage must subscribe to them and call [`FrameSource::set_world`].
    fn wants_world(&self) -> bool {
        false
    }

    /// The newest state of the fake world; every other source ignores it.
    fn set_world(&mut self, world: &WorldState) {
        let _ = world;
    }

    /// Captures the next stereo pair into `frame` (left image, then right image) and fills
    /// `header`'s frame fields and `header.header.trace` (origin = this frame). The
    /// publisher's own fields (`header.header.tick`, `seq`, `publish_ns`) are left to the
    /// caller. `now_ns` is the pipeline clock. On an error or a non-[`CaptureStatus::Frame`]
    /// status neither the header nor the frame's meaning is defined: do not publish.
    fn capture(
        &mut self,
        now_ns: u64,
        frame: &mut [u8],
        header: &mut FrameHeader,
    ) -> Result<CaptureStatus, CameraError>;
}

/// Builds the source a configuration describes. Files (calibration, robot, recordings) are
/// read now and errors name them; v4l2 devices open on the first capture, so a camera that
/// is unplugged at start-up is reported per frame and retried like one that disappears later.
pub fn open(config: &SourceConfig) -> Result<Box<dyn FrameSource>, CameraError> {
    Ok(match config {
        #[cfg(feature = "fake")]
        SourceConfig::Fake {
            calibration,
            robot,
            seed,
            motion_blur,
        } => Box::new(FakeSource::load(calibration, robot, *seed, *motion_blur)?),
        #[cfg(not(feature = "fake"))]
        SourceConfig::Fake { .. } => return Err(CameraError::FakeNotBuilt),
        SourceConfig::V4l2 { left, right } => {
            Box::new(V4l2Source::new(left.clone(), right.clone())?)
        }
        SourceConfig::File { left, right, loop_ } => {
            Box::new(FileSource::new(left, right, *loop_)?)
        }
    })
}
