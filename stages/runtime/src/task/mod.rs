//! One definition per stage, run by either executor.
//!
//! A stage is a [`StageDef`]: its command line, what it loads before it touches iceoryx2
//! ([`StageDef::prepare`], which `--check` stops after), how it builds its [`Task`] from a
//! [`Ports`] factory, and the task's `step` / `shutdown` / `summary`. The step is pure with
//! respect to time: the wake-up and the pipeline clock arrive in its [`Ctx`]. Two executors
//! drive the same definition:
//! - [`run_stage`]: the stage's own process over iceoryx2 (a `main.rs` is one call), the
//!   shutdown under [`crate::run_guarded`], so it runs after a return, an error or a panic;
//! - [`crate::inprocess`]: every stage of a pipeline in one thread on simulated time, with
//!   the same lockstep gate as the process runtime.
//!
//! That is what keeps `myoflow run --in-process` and the multi-process lockstep run equal:
//! there is one loop body per stage, not one per executor.

pub mod io;
mod process;

pub use self::process::run_stage;

use crate::config::{Schedule, StageArgs};
use crate::guard::ExitCause;
use crate::stage::Wake;
use myoflow_schema::StageHealth;

/// What a task's step, build or shutdown may fail with: any error, its message (and
/// sources) printed by the executor.
pub type TaskError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Whether the stage goes on after a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    Continue,
    /// Its work is done (a recording ended): the executor stops it, shutdown included.
    Stop,
}

/// What the executor lends a step: the clock and the stage's reported state.
pub trait Host {
    /// The pipeline clock, ns: CLOCK_MONOTONIC in real time, the tick's simulated time in
    /// lockstep. Read it as a message is sent (`publish_ns`).
    fn now_ns(&self) -> u64;
    /// Lockstep: the supervisor's tick being stepped (None in real time).
    fn lockstep_tick(&self) -> Option<u64>;
    /// Reported in the stage's heartbeats from now on.
    fn set_health(&mut self, health: StageHealth);
    /// Real time: puts the periodic deadlines at `at_ns` plus whole periods
    /// ([`crate::Stage::align_deadlines`]); whether they moved. Lockstep: never.
    fn align_deadlines(&mut self, at_ns: u64) -> Result<bool, crate::Error>;
}

/// A step's view of the executor: why it woke, and the clock.
pub struct Ctx<'a> {
    /// The wake-up (deadline or tick, inputs with samples, the clock at the wake-up).
    pub wake: Wake,
    host: &'a mut dyn Host,
}

impl<'a> Ctx<'a> {
    pub fn new(wake: Wake, host: &'a mut dyn Host) -> Self {
        Self { wake, host }
    }

    /// See [`Host::now_ns`].
    pub fn now_ns(&self) -> u64 {
        self.host.now_ns()
    }

    /// See [`Host::lockstep_tick`].
    pub fn lockstep_tick(&self) -> Option<u64> {
        self.host.lockstep_tick()
    }

    /// See [`Host::set_health`].
    pub fn set_health(&mut self, health: StageHealth) {
        self.host.set_health(health);
    }

    /// See [`Host::align_deadlines`].
    pub fn align_deadlines(&mut self, at_ns: u64) -> Result<bool, crate::Error> {
        self.host.align_deadlines(at_ns)
    }
}

/// A built stage: its ports and state.
pub trait Task {
    /// The stage's own part of its summary line (`extra`).
    type Summary: serde::Serialize;
    /// One wake-up: read the inputs, run the stage's law, publish.
    fn step(&mut self, ctx: &mut Ctx<'_>) -> Result<Flow, TaskError>;
    /// After the loop, however it ended (its `cause`): the last words on the outputs (the
    /// motor driver's safe stop). An error here is the stage's exit error.
    fn shutdown(&mut self, _ctx: &mut Ctx<'_>, _cause: ExitCause) -> Result<(), TaskError> {
        Ok(())
    }
    fn summary(&self) -> Self::Summary;
}

/// A stage, declared once for both executors.
pub trait StageDef {
    /// The binary's command line (with the runtime's [`StageArgs`] flattened into it).
    type Args: clap::Parser;
    /// What [`StageDef::prepare`] loaded and checked.
    type Prepared;
    type Task<P: io::Ports>: Task;
    /// The stage's default name (`--stage-name` overrides it).
    const NAME: &'static str;
    const SCHEDULE: Schedule;
    fn stage_args(args: &Self::Args) -> &StageArgs;
    /// Loads and validates the stage's files. Runs before the stage exists: `--check`
    /// ends after it, and a bad file fails before anything is created.
    fn prepare(args: &Self::Args) -> Result<Self::Prepared, TaskError>;
    /// Creates the ports and does the slow start-up (after the stage handles SIGTERM).
    fn build<P: io::Ports>(
        prepared: Self::Prepared,
        ports: &mut P,
    ) -> Result<Self::Task<P>, TaskError>;
}

/// The clock of the stage's configuration is lockstep.
pub fn is_lockstep(config: &crate::StageConfig) -> bool {
    matches!(config.clock, crate::Clock::Lockstep { .. })
}
