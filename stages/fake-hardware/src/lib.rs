//! Fake-hardware stage core: the plant and the badminton world stepped at 1 kHz from the
//! motor driver's target tensions, answering with the boards' sensor readings and, for the
//! fake camera, the world's ground truth; and a record of how each trial went.
//!
//! [`FakeHardware::step`] is the whole 1 ms cycle and writes into caller-provided schema
//! values (loaned iceoryx2 samples in the stage binary); it neither allocates nor reads a
//! clock. Motion events from the converter delimit trials ([`FakeHardware::on_motion_event`]):
//! each trial starts with the shuttle back at its launch state, and ends with a
//! [`TrialOutcome`].

mod args;
mod error;
mod hardware;
mod outcome;
mod scene;
mod stage;

pub use args::*;
pub use error::FakeHardwareError;
pub use hardware::{FakeHardware, LastCommand, SETTLE_S};
pub use outcome::TrialOutcome;
pub use scene::SceneFile;
pub use stage::{FakeHardwareStage, FakeHardwareSummary, FakeHardwareTask};
