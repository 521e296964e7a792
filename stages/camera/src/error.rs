//! Why a source could not be built or a frame could not be captured.

#[cfg(feature = "fake")]
use myoflow_fakehw::camera::{CalibrationError, RenderError};
#[cfg(feature = "fake")]
use myoflow_model::DescriptionError;

/// Every message names the camera (`left`/`right`) and its device or file where one is
/// involved.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    #[cfg(feature = "fake")]
    #[error("fake camera: {0}")]
    Calibration(#[from] CalibrationError),
    #[cfg(feature = "fake")]
    #[error("fake camera: {0}")]
    Robot(#[from] DescriptionError),
    #[cfg(feature = "fake")]
    #[error("fake camera: rendering failed: {0}")]
    Render(#[from] RenderError),
    /// The robot build leaves the simulator out; a pipeline that asks for it is refused
    /// with the way to build it in, rather than with a missing-binary error.
    #[error(
        "the fake camera source is not in this build (built without the cargo feature `fake`): \
         build with default features, e.g. `cargo build --release`, to render the fake world"
    )]
    FakeNotBuilt,
    #[error("fake camera: world state rejected: {problem}")]
    World { problem: String },
    #[error(
        "frame buffer holds {got} bytes, expected {expected} (two {width}x{height} BGR8 images, stride {stride})"
    )]
    BufferSize {
        expected: usize,
        got: usize,
        width: u32,
        height: u32,
        stride: u32,
    },
    #[error(
        "{camera} camera {source_name}: cannot open: {problem}; next attempt in {retry_in_ns} ns"
    )]
    Open {
        camera: &'static str,
        source_name: String,
        problem: String,
        /// Back-off until the next attempt, ns on the pipeline clock (0: no retry).
        retry_in_ns: u64,
    },
    #[error(
        "{camera} camera {source_name}: not open (it failed before); next reopen attempt at {retry_at_ns} ns"
    )]
    Unavailable {
        camera: &'static str,
        source_name: String,
        /// Pipeline time of the next reopen attempt, ns.
        retry_at_ns: u64,
    },
    #[error("{camera} camera {source_name}: {problem}")]
    Read {
        camera: &'static str,
        source_name: String,
        problem: String,
    },
    #[error(
        "{camera} camera {source_name}: frame is {width}x{height} with OpenCV type {cv_type}; \
         expected 8-bit BGR at 1920x1080 (thinned) or 960x540 (copied)"
    )]
    FrameSize {
        camera: &'static str,
        source_name: String,
        width: i32,
        height: i32,
        cv_type: i32,
    },
}
