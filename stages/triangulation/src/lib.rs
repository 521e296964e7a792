//! Triangulation stage: the racket's ArUco marker and the shuttle's cork found in both eye
//! images, triangulated into the robot's base frame.
//!
//! The pure core is [`Triangulator`]: built once from the stereo calibration file
//! ([`StereoCalibration`], the camera model shared with the fake cameras' renderer), the
//! racket geometry of the robot description ([`RacketGeometry`]) and
//! [`TriangulatorParams`]; then [`Triangulator::step`] turns one stereo frame (the camera's
//! loaned sample, read in place) into [`myoflow_schema::Targets`]. No I/O, and no clock of
//! its own: [`Triangulator::set_clock`] hands it one to time its parts ([`PartCosts`]), which
//! never changes a result. No allocation per frame beyond what OpenCV's detector does
//! internally (its candidate contours) and the id's quad it hands back.
//!
//! Per frame: the marker (only the configured id) is searched in a window around its
//! predicted position in each image, sized from the marker's own size in pixels and its
//! motion, else along the epipolar band of where the other image saw it, else (lost in
//! both) in one whole image, downscaled as far as the marker's last seen size allows, where
//! it changed since that image's last lost search found nothing, and refined in a
//! full-resolution window (with a full-resolution tile every few lost searches, for what
//! that cannot see); the cork likewise by an HSV threshold and its
//! centroid. Finds after a loss in both images are counted ([`TrackCounts`]). Matched
//! left/right pixels are undistorted, checked against the epipolar
//! constraint (Sampson distance) and triangulated (DLT). For the racket the marker square
//! is fitted to its four corners (Kabsch), refined on the stereo reprojection error from
//! both planar solutions, and the face centre placed at its offset in the marker frame.
//!
//! The face centre sits 0.2 m from a 5 cm marker, so small orientation errors grow tenfold
//! there; a racket observation is only valid when the marker's edges are sharp (motion blur
//! shifts corners), the pose is unambiguous and its expected error at the face centre is
//! small. Otherwise it is "not seen" rather than a confident wrong position.

mod args;
mod cost;
pub mod geometry;
mod marker;
mod racket;
mod search;
mod shuttle;
mod stage;
mod triangulator;

pub use args::*;
pub use cost::{Clock, PartCosts};
pub use myoflow_camera_model::{CalibrationError, PinholeCamera, StereoCalibration};
pub use racket::{RacketError, RacketGeometry};
pub use search::Search;
pub use stage::{PerTarget, TriangulationStage, TriangulationSummary, TriangulationTask};
pub use triangulator::{
    StepReport, TrackCounts, TriangulationError, Triangulator, TriangulatorParams,
};
