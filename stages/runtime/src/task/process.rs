//! The process executor: a stage's `main` is `run_stage::<Its>()`.

use super::io::StagePorts;
use super::{Ctx, Flow, Host, StageDef, Task, TaskError};
use crate::guard::{ExitCause, run_guarded};
use crate::stage::{Inputs, Stage, Wake};
use crate::summary::print_summary;
use myoflow_schema::StageHealth;
use std::process::ExitCode;

impl Host for Stage {
    fn now_ns(&self) -> u64 {
        Stage::now_ns(self)
    }
    fn lockstep_tick(&self) -> Option<u64> {
        Stage::lockstep_tick(self)
    }
    fn set_health(&mut self, health: StageHealth) {
        Stage::set_health(self, health);
    }
    fn align_deadlines(&mut self, at_ns: u64) -> Result<bool, crate::Error> {
        Stage::align_deadlines(self, at_ns)
    }
}

/// Runs stage `D` as this process: parses its command line, prepares (`--check` ends
/// there), creates the stage and its task, loops on [`Stage::wait`] until a stop signal or
/// [`Flow::Stop`], then runs the task's shutdown on every way out (return, error, panic) and
/// prints the summary line. Errors go to stderr as `Error: …` with their causes.
pub fn run_stage<D: StageDef>() -> ExitCode {
    match run::<D>() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("Error: {e}");
            let mut source = e.source();
            if source.is_some() {
                eprintln!("\nCaused by:");
            }
            let mut i = 0;
            while let Some(s) = source {
                eprintln!("    {i}: {s}");
                source = s.source();
                i += 1;
            }
            ExitCode::FAILURE
        }
    }
}

fn run<D: StageDef>() -> Result<(), TaskError> {
    let args = <D::Args as clap::Parser>::parse();
    let prepared = D::prepare(&args)?;
    let config = D::stage_args(&args).config(D::NAME, D::SCHEDULE)?;
    let stage = Stage::new(config).map_err(|e| format!("starting the stage: {e}"))?;
    let mut ports = StagePorts(stage);
    let task = D::build(prepared, &mut ports)?;
    let mut running = Running {
        task,
        stage: ports.0,
        shutdown: Ok(()),
    };
    run_guarded(&mut running, Running::run, Running::stop)?;
    running.shutdown
}

/// Fields drop in order: the task first, so that its ports are gone when the stage's drop
/// releases the namespace (iceoryx2 counts a node alive while a port of it exists; with the
/// stage first, a stage that failed on its own left the namespace's node counter behind).
struct Running<T: Task> {
    task: T,
    stage: Stage,
    shutdown: Result<(), TaskError>,
}

impl<T: Task> Running<T> {
    fn run(&mut self) -> Result<(), TaskError> {
        while let Some(wake) = self.stage.wait()? {
            if self.task.step(&mut Ctx::new(wake, &mut self.stage))? == Flow::Stop {
                break;
            }
        }
        Ok(())
    }

    fn stop(&mut self, cause: ExitCause) {
        let wake = Wake {
            now_ns: self.stage.now_ns(),
            tick: None,
            inputs: Inputs::default(),
        };
        self.shutdown = self
            .task
            .shutdown(&mut Ctx::new(wake, &mut self.stage), cause);
        let extra = serde_json::to_value(self.task.summary())
            .unwrap_or_else(|e| serde_json::json!({ "summary_error": e.to_string() }));
        print_summary(&self.stage, extra);
    }
}
