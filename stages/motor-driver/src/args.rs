//! The stage binary's command line, in the library so that the supervisor's in-process
//! mode parses a pipeline file's arguments exactly as the process would.

use clap::{Parser, ValueEnum};
use myoflow_runtime::{Schedule, StageArgs};
use std::path::PathBuf;
use std::time::Duration;

/// The stage's schedule unless its arguments set one: 1 kHz, the paper's muscle loop.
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
}

impl Args {
    /// The driver's parameters these arguments give, for the process and the supervisor's
    /// in-process mode alike.
    pub fn params(&self) -> crate::MotorDriverParams {
        crate::MotorDriverParams {
            watchdog_ns: self.watchdog_ms.saturating_mul(1_000_000),
            ..crate::MotorDriverParams::default()
        }
    }
}
