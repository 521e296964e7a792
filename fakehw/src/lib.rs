//! The deterministic fake hardware: what stands in for Kengoro's arm, the badminton scene
//! and the head cameras when the robot is not there.
//!
//! - [`plant`]: the arm's rigid-body dynamics driven by muscle tensions through the TRUE
//!   tendon paths, which differ from the kinematic model's by a seeded error — the model
//!   error the paper's two modifiers exist to correct; muscles with elastic units and
//!   motors; sensors; a board-level watchdog.
//! - [`world`]: the shuttlecock, the racket face and continuous hit detection.
//! - [`camera`]: the stereo calibration and the renderer that draws what the eyes see.
//! - [`truth`]: ground truth at an instant, for tests and reports.
//! - [`track`]: the plant tracking a motion under Eq. (2) without the pipeline.
//!
//! Everything steps in simulated time from seeded generators: the same seed and inputs
//! give bit-identical states.

pub mod camera;
pub mod plant;
pub mod track;
pub mod truth;
pub mod world;
