//! `myoflow run --in-process`: the same stage definitions the binaries run
//! ([`myoflow_runtime::StageDef`]), in one process and one thread, in the pipeline file's
//! order, driven by the runtime's in-process executor under the lockstep rules of the
//! multi-process run (a stage at tick k sees only what was published before tick k). Its
//! `log_hash` equals the multi-process lockstep run's.

use crate::lockstep::{StopRule, TICK_NS};
use crate::pipeline::StageKind;
use anyhow::{Context, Result};
use clap::Parser;
use myoflow_runtime::TaskError;
use myoflow_runtime::inprocess::Runner;
use myoflow_schema::MotionEvent;
use serde_json::Value;
use std::time::Instant;

pub use myoflow_runtime::inprocess::WireMsg;

/// A task error as an anyhow error, its causes kept.
pub(crate) fn task_error(e: TaskError) -> anyhow::Error {
    anyhow::Error::from_boxed(e)
}

/// A stage's arguments parsed as its binary parses them.
pub(crate) fn parse<A: Parser>(binary: &str, args: &[String]) -> Result<A> {
    A::try_parse_from(std::iter::once(binary.to_owned()).chain(args.iter().cloned()))
        .with_context(|| format!("{binary}: arguments {args:?}"))
}

/// The binary's file name (pipeline files may give a path).
pub(crate) fn base_name(binary: &str) -> &str {
    std::path::Path::new(binary)
        .file_name()
        .and_then(|f| f.to_str())
        .unwrap_or(binary)
}

/// One stage of the pipeline file, its arguments already substituted.
pub struct StagePlan {
    pub name: String,
    pub binary: String,
    pub args: Vec<String>,
}

impl StagePlan {
    /// The stages of a supervisor's plan, with the arguments the processes would get.
    pub fn all_of(plan: &crate::supervise::Plan) -> Vec<StagePlan> {
        plan.stages
            .iter()
            .map(|s| StagePlan {
                name: s.spec.name.clone(),
                binary: s.spec.binary.clone(),
                args: s.args.clone(),
            })
            .collect()
    }
}

/// What an in-process run reports.
pub struct Report {
    pub log_hash: u64,
    pub ticks: u64,
    pub wall_s: f64,
    /// Per stage in file order: name, messages published, log hash.
    pub stages: Vec<(String, u64, u64)>,
    /// The fake hardware's trial outcomes (null without one).
    pub trials: Value,
}

/// A runner with the stages of `plan` that `active` selects (by position); the others
/// hold their place without running (replay feeds their outputs).
pub fn runner(plan: &[StagePlan], active: impl Fn(usize) -> bool) -> Result<Runner> {
    let mut runner = Runner::new(TICK_NS);
    for (i, p) in plan.iter().enumerate() {
        if active(i) {
            add(&mut runner, p).with_context(|| format!("stage '{}'", p.name))?;
        } else {
            runner.add_idle(&p.name);
        }
    }
    Ok(runner)
}

/// Adds the stage definition of the plan's binary: the one place a stage kind becomes the
/// library type its binary runs.
fn add(runner: &mut Runner, p: &StagePlan) -> Result<()> {
    let Some(kind) = StageKind::of_binary(&p.binary) else {
        let known: Vec<&str> = StageKind::ALL.iter().map(|k| k.binary()).collect();
        anyhow::bail!(
            "binary '{}' has no in-process form (known: {})",
            base_name(&p.binary),
            known.join(", ")
        );
    };
    let (name, args) = (p.name.as_str(), p.args.as_slice());
    match kind {
        #[cfg(not(feature = "fake"))]
        StageKind::FakeHardware => anyhow::bail!("{}", crate::preflight::FAKE_NOT_BUILT),
        #[cfg(feature = "fake")]
        StageKind::FakeHardware => {
            runner.add::<myoflow_fake_hardware::FakeHardwareStage>(name, args)
        }
        StageKind::Camera => runner.add::<myoflow_camera::CameraStage>(name, args),
        StageKind::Triangulation => {
            runner.add::<myoflow_triangulation::TriangulationStage>(name, args)
        }
        StageKind::Modifier => runner.add::<myoflow_modifier::ModifierStage>(name, args),
        StageKind::Converter => runner.add::<myoflow_converter::ConverterStage>(name, args),
        StageKind::MotorDriver => runner.add::<myoflow_motor_driver::MotorDriverStage>(name, args),
    }
    .map_err(task_error)
}

/// The fake hardware's trial outcomes (null without one).
pub fn trials(runner: &Runner) -> Value {
    runner
        .summaries()
        .into_iter()
        .find_map(|s| s.get("trials").cloned())
        .unwrap_or(Value::Null)
}

/// The order the stages shut down in: the supervisor's (`stop_order`, then file order).
fn stop_order(plan: &crate::supervise::Plan) -> Vec<usize> {
    let mut order: Vec<usize> = (0..plan.stages.len()).collect();
    order.sort_by_key(|&i| (plan.stages[i].spec.stop_order, i));
    order
}

/// Runs the pipeline's stages in one thread until `stop` says so, then shuts them down in
/// the supervisor's order (the motor driver's safe stop before the hardware's last look).
pub fn run(plan: &crate::supervise::Plan, mut stop: StopRule) -> Result<Report> {
    let stages = StagePlan::all_of(plan);
    let mut runner = runner(&stages, |_| true)?;
    let started = Instant::now();
    let mut events: Vec<MotionEvent> = Vec::new();
    loop {
        events.clear();
        let tick = runner
            .tick(&[], |_, msg| {
                if let Some(e) = msg.decode::<MotionEvent>()
                    && msg.service == myoflow_schema::Service::MotionEvent
                {
                    events.push(e);
                }
            })
            .map_err(task_error)?;
        if stop.after_tick(tick, events.iter()) {
            break;
        }
    }
    let (log_hash, ticks, per_stage) = (runner.log_hash(), runner.ticks(), runner.stages());
    runner.shutdown(&stop_order(plan)).map_err(task_error)?;
    Ok(Report {
        log_hash,
        ticks,
        wall_s: started.elapsed().as_secs_f64(),
        stages: per_stage,
        trials: trials(&runner),
    })
}
