//! The stage binary's command line, in the library so that the supervisor's in-process
//! mode parses a pipeline file's arguments exactly as the process would.

use clap::{Parser, ValueEnum};
use myoflow_runtime::{Schedule, StageArgs};
use std::path::PathBuf;
use std::time::Duration;

/// The stage's schedule unless its arguments set one: 1 kHz, the paper's muscle loop. The
/// loop itself runs on each sensor reading (see [`crate::Pace`]); the timer's ticks watch for
/// readings that stop.
pub const DEFAULT_SCHEDULE: Schedule = Schedule::Periodic {
    period: Duration::from_millis(1),
};

#[derive(Clone, Copy, ValueEnum)]
pub enum Backend {
    /// The fake-hardware process, over iceoryx2.
    Fake,
}

#[derive(Parser)]
#[command(about = "Motor driver: muscle-length control (Eq. 2) with limits and watchdog")]
pub struct Args {
    #[command(flatten)]
    pub stage: StageArgs,
    #[arg(long)]
    pub robot: PathBuf,
    #[arg(long, value_enum, default_value = "fake")]
    pub backend: Backend,
    /// A reference older than this holds, then ramps to offset tension, ms.
    #[arg(long, default_value_t = 20)]
    pub watchdog_ms: u64,
    /// No new sensor reading for this long trips the driver to offset tensions, ms (the
    /// boards sample at 1 kHz: 5 missed samples).
    #[arg(long, default_value_t = 5)]
    pub reading_timeout_ms: u64,
    /// The backend failing on every cycle for this long ends the driver with an error
    /// (offset tensions first; the supervisor restarts it and so reconnects), ms.
    #[arg(long, default_value_t = 1000)]
    pub backend_failure_ms: u64,
    /// Fault tests only: force a failure at a step, KIND@STEP with KIND panic, error or
    /// backend (receive fails from then on), to check the safe stop of every exit path.
    #[arg(long)]
    pub inject_fault: Option<crate::Fault>,
}

impl Args {
    /// The driver's parameters these arguments give, for the process and the supervisor's
    /// in-process mode alike.
    pub fn params(&self) -> crate::MotorDriverParams {
        crate::MotorDriverParams {
            watchdog_ns: self.watchdog_ms.saturating_mul(1_000_000),
            reading_timeout_ns: self.reading_timeout_ms.saturating_mul(1_000_000),
            ..crate::MotorDriverParams::default()
        }
    }
}
