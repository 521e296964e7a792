//! The seam between the driver and the motors: the fake hardware over iceoryx2 today, a
//! real motor bus tomorrow, an in-process plant in tests.

use myoflow_schema::{MotorCommand, SensorReading};

/// Why a backend could not send or receive. Carries the backend's name so a log line says
/// which bus failed.
#[derive(Debug, thiserror::Error)]
pub enum BackendError {
    /// The other side is not there (process gone, bus unplugged); the driver's loop keeps
    /// running and the motor boards' own watchdog relaxes the motors.
    #[error("motor backend `{backend}`: not connected: {detail}")]
    Disconnected {
        backend: &'static str,
        detail: String,
    },
    /// The backend's transport reported an error.
    #[error("motor backend `{backend}`: {detail}")]
    Transport {
        backend: &'static str,
        detail: String,
        #[source]
        source: Option<Box<dyn std::error::Error + Send + Sync>>,
    },
    /// The hardware's answer does not fit the robot (muscle count, board ids).
    #[error("motor backend `{backend}`: {detail}")]
    Mismatch {
        backend: &'static str,
        detail: String,
    },
}

/// What the driver needs from the motors: send the targets, read the sensors.
///
/// Called once per control cycle from the driver's loop; implementations should not block
/// longer than a small fraction of the 1 ms period and should not allocate on success.
pub trait MotorBackend {
    /// Sends one command (target tensions already clamped to `[0, T_max]`).
    fn send(&mut self, cmd: &MotorCommand) -> Result<(), BackendError>;

    /// Writes the oldest reading not yet received into `out` and returns `true`, or returns
    /// `false` and leaves `out` untouched when nothing new has arrived since the last call
    /// (the driver then keeps using its previous reading). Oldest first, not newest: after
    /// a stall the driver runs Eq. (2) on every sample the boards took in it, so each board
    /// sample gives one muscle state and the modifier's record has no hole.
    fn receive(&mut self, out: &mut SensorReading) -> Result<bool, BackendError>;
}
