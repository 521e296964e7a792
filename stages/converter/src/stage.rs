//! The converter as a stage: plays the motion at 1 kHz trial after trial, turns joint
//! references into muscle-length references with the model and the modifier's corrections.
//! One definition for the process (`main.rs`) and the in-process runner.

use crate::{Args, Converter, DEFAULT_SCHEDULE, PhaseLock};
use myoflow_model::{Motion, Robot};
use myoflow_runtime::{
    Ctx, Flow, Keep, Ports, Reader, Schedule, Sendable, SliceReader, SliceView, StageArgs,
    StageDef, Task, TaskError, Trigger, Writer,
};
use myoflow_schema::{CorrectionsHeader, MotionEvent, MuscleRef, MuscleState, Service};
use serde::Serialize;

/// The converter stage (`myoflow-converter`).
pub struct ConverterStage;

/// The converter with its ports.
pub struct ConverterTask<P: Ports> {
    converter: Converter,
    states: P::Sub<MuscleState>,
    corrections: P::SliceSub<f64, CorrectionsHeader>,
    refs: P::Pub<MuscleRef>,
    events: P::Pub<MotionEvent>,
    seq: u64,
    event_seq: u64,
    /// Real time: keeps the deadlines half a period from the boards' samples.
    phase: PhaseLock,
}

/// The converter's part of its summary line.
#[derive(Debug, Serialize)]
pub struct ConverterSummary {
    /// Cycles whose agonist correction could not be mapped (state estimate failed).
    pub agonist_failures: u64,
    /// Where the converter is in its trials.
    pub phase: String,
    /// Real time: how often the deadlines moved to half a period after the motor boards'
    /// samples ([`PhaseLock`]); 0 in lockstep.
    pub phase_alignments: u64,
}

impl StageDef for ConverterStage {
    type Args = Args;
    type Prepared = Converter;
    type Task<P: Ports> = ConverterTask<P>;
    const NAME: &'static str = "converter";
    const SCHEDULE: Schedule = DEFAULT_SCHEDULE;

    fn stage_args(args: &Args) -> &StageArgs {
        &args.stage
    }

    fn prepare(args: &Args) -> Result<Converter, TaskError> {
        let robot = Robot::load(&args.robot)?;
        let motion = Motion::load(&args.motion, &robot)?;
        Ok(Converter::new(&robot, &motion, args.params())?)
    }

    fn build<P: Ports>(converter: Converter, ports: &mut P) -> Result<ConverterTask<P>, TaskError> {
        let period_ns = ports.config().schedule.period_ns();
        Ok(ConverterTask {
            converter,
            states: ports.subscriber(Service::MuscleState, Keep::Latest, Trigger::Poll)?,
            corrections: ports.slice_subscriber(
                Service::Corrections,
                Keep::All(4),
                Trigger::Poll,
            )?,
            refs: ports.publisher(Service::MuscleRef)?,
            events: ports.publisher(Service::MotionEvent)?,
            seq: 0,
            event_seq: 0,
            phase: PhaseLock::new(period_ns),
        })
    }
}

impl<P: Ports> Task for ConverterTask<P> {
    type Summary = ConverterSummary;

    fn step(&mut self, ctx: &mut Ctx<'_>) -> Result<Flow, TaskError> {
        let Some(tick) = ctx.wake.tick else {
            return Ok(Flow::Continue);
        };
        while let Some(c) = self.corrections.take()? {
            match self.converter.apply_corrections(c.header(), c.payload()) {
                Ok(d) => eprintln!("converter: corrections {d:?}"),
                Err(e) => eprintln!("converter: corrections rejected: {e}"),
            }
        }
        let fresh = self.states.refresh()?;
        let mut r = self.refs.loan()?;
        let out = self
            .converter
            .step(ctx.wake.now_ns, self.states.last(), &mut r);
        self.seq += 1;
        r.header.tick = tick.index;
        r.header.seq = self.seq;
        // Every stage stamps `publish_ns` as it sends (docs/architecture.md), so a hop is
        // transport and waiting only, the publisher's processing is its own figure.
        r.header.publish_ns = ctx.now_ns();
        r.send()?;
        if let Some(mut e) = out.event {
            self.event_seq += 1;
            e.header.tick = tick.index;
            e.header.seq = self.event_seq;
            e.header.publish_ns = ctx.now_ns();
            self.events.publish(&e)?;
        }
        // After this cycle's reference is out: real time only (lockstep keeps its grid).
        if fresh
            && ctx.lockstep_tick().is_none()
            && let Some(s) = self.states.last()
            && let Some(at) = self
                .phase
                .observe(tick.deadline_ns, s.header.trace.origin_capture_ns)
            && ctx.align_deadlines(at)?
        {
            self.phase.moved();
        }
        Ok(Flow::Continue)
    }

    fn summary(&self) -> ConverterSummary {
        ConverterSummary {
            agonist_failures: self.converter.agonist_failures(),
            phase: format!("{:?}", self.converter.phase()),
            phase_alignments: self.phase.alignments(),
        }
    }
}
