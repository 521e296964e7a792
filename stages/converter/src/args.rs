//! The stage binary's command line, in the library so that the supervisor's in-process
//! mode parses a pipeline file's arguments exactly as the process would.

use clap::Parser;
use myoflow_runtime::{Schedule, StageArgs};
use std::path::PathBuf;
use std::time::Duration;

/// The stage's schedule unless its arguments set one: 1 kHz, the paper's muscle loop.
pub const DEFAULT_SCHEDULE: Schedule = Schedule::Periodic {
    period: Duration::from_millis(1),
};

#[derive(Parser)]
#[command(about = "Joint-muscle converter: motion -> reference muscle lengths")]
pub struct Args {
    #[command(flatten)]
    pub stage: StageArgs,
    #[arg(long)]
    pub robot: PathBuf,
    #[arg(long)]
    pub motion: PathBuf,
    /// Trials to play (0: repeat forever).
    #[arg(long, default_value_t = 1)]
    pub trials: u32,
    /// Hold the first pose this long before the first trial, ms.
    #[arg(long, default_value_t = 500)]
    pub lead_in_ms: u64,
    /// Pause between trials, ms.
    #[arg(long, default_value_t = 1000)]
    pub pause_ms: u64,
}

impl Args {
    /// The converter's parameters these arguments give, for the process and the
    /// supervisor's in-process mode alike. The lead-in and the pause are given in ms and
    /// counted in cycles of the default 1 ms period.
    pub fn params(&self) -> crate::ConverterParams {
        let p = crate::ConverterParams::default();
        let cycles = |ms: u64| ms.saturating_mul(1_000_000) / p.period_ns.max(1);
        crate::ConverterParams {
            trials: self.trials,
            lead_in_cycles: cycles(self.lead_in_ms),
            pause_cycles: cycles(self.pause_ms),
            ..p
        }
    }
}
