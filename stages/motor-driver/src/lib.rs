//! Motor driver stage: the muscle-length controller of the paper's Eq. (2) at 1 kHz, the
//! tension limits, a watchdog on the reference, and the hardware backend trait.
//!
//! The pure core is [`MotorDriver`]: every control cycle it takes the newest reference
//! lengths from the converter and the newest sensor reading, and writes the motor command
//! (target tensions) and the muscle state for the converter and the modifier. It reads no
//! clock (time comes in as `now_ns`), does no I/O and does not allocate after
//! [`MotorDriver::new`]. The binary wires it to iceoryx2 and to a [`MotorBackend`]: the fake
//! hardware process now, a real motor bus later behind the same trait.
//!
//! Safety comes first in every path: whatever the inputs (NaN or infinite lengths, a
//! wrong muscle count, a reference that stops arriving), every target tension is finite and
//! inside `[0, T_max]` of its muscle, and a broken input falls back to the offset tension,
//! the one command that neither drives nor drops the arm.

mod args;
mod backend;
mod driver;
mod fault;
mod pace;
mod params;
mod stage;

pub use args::*;
pub use backend::{BackendError, MotorBackend};
pub use driver::{DriverError, DriverMode, MotorDriver, StepReport};
pub use fault::{Fault, FaultKind};
pub use pace::{Pace, ReadingWatch};
pub use params::MotorDriverParams;
pub use stage::{
    DriverSetup, FakeBackend, MotorDriverStage, MotorDriverSummary, MotorDriverTask, SafeStop,
};
