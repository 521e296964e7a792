//! The robot as pure math: its description file, kinematics, tendon paths, the muscle and
//! racket Jacobians, rigid-body dynamics, joint estimation from muscle lengths, and the paper's control laws.
//!
//! Nothing here does I/O beyond reading a description file, and nothing reads a clock: the
//! stages call these functions at their own rates, and the fake hardware builds its "true"
//! robot from the same types with perturbed tendon paths.

pub mod description;
pub mod dynamics;
pub mod estimation;
mod file_error;
pub mod ik;
pub mod kinematics;
pub mod laws;
pub mod mjcf;
pub mod motion;
mod robot;
pub mod wire_fit;

pub use description::DescriptionError;
pub use estimation::{EstimateReport, EstimatorParams, JointEstimator};
pub use file_error::FileError;
pub use kinematics::Kinematics;
pub use motion::{Motion, MotionError};
pub use robot::{Joint, Link, Marker, Muscle, Racket, Robot, ViaPoint};
pub use wire_fit::WireFitError;
