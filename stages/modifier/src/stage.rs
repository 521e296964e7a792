//! The modifier as a stage: records tensions and vision over each motion; when it ends,
//! publishes the antagonist (Eq. 1) and agonist (Eqs. 3-4) corrections for the next trial.
//! One definition for the process (`main.rs`) and the in-process runner.

use crate::{Args, DEFAULT_SCHEDULE, Modifier, REF_QUEUE, STATE_QUEUE, TrialReport};
use myoflow_model::{Motion, Robot};
use myoflow_runtime::{
    Ctx, Flow, Keep, Ports, Reader, Schedule, Sendable, SliceLoanMut, SliceWriter, StageArgs,
    StageDef, Task, TaskError, Trigger,
};
use myoflow_schema::{CorrectionsHeader, MotionEvent, MuscleRef, MuscleState, Service, Targets};
use serde::Serialize;

/// The modifier stage (`myoflow-modifier`).
pub struct ModifierStage;

/// The modifier with its ports and the trials it reported.
pub struct ModifierTask<P: Ports> {
    robot: Robot,
    modifier: Modifier,
    states: P::Sub<MuscleState>,
    refs: P::Sub<MuscleRef>,
    targets: P::Sub<Targets>,
    events: P::Sub<MotionEvent>,
    out: P::SlicePub<f64, CorrectionsHeader>,
    seq: u64,
    /// Each finished trial (one per trial: a few dozen at most).
    reports: Vec<TrialLine>,
    /// The trials a step finished (kept to reuse its capacity).
    finished: Vec<TrialReport>,
}

/// One finished trial in the summary line.
#[derive(Debug, Clone, Serialize)]
pub struct TrialLine {
    pub trial: u32,
    /// Cycles in the motion, and those that had a muscle state.
    pub cycles: u64,
    pub recorded_cycles: u64,
    /// States taken while the driver's watchdog held, left out.
    pub watchdog_samples: u64,
    /// `recorded_cycles / cycles`.
    pub coverage: f64,
    /// Largest and mean measured antagonist tension, N.
    #[serde(rename = "antagonist_peak_N")]
    pub antagonist_peak_n: f64,
    #[serde(rename = "antagonist_mean_N")]
    pub antagonist_mean_n: f64,
    /// Whether the next trial's corrections carry an agonist correction.
    pub agonist_valid: bool,
}

/// The modifier's part of its summary line.
#[derive(Debug, Serialize)]
pub struct ModifierSummary {
    pub reports: Vec<TrialLine>,
}

impl StageDef for ModifierStage {
    type Args = Args;
    type Prepared = (Robot, Modifier);
    type Task<P: Ports> = ModifierTask<P>;
    const NAME: &'static str = "modifier";
    const SCHEDULE: Schedule = DEFAULT_SCHEDULE;

    fn stage_args(args: &Args) -> &StageArgs {
        &args.stage
    }

    fn prepare(args: &Args) -> Result<(Robot, Modifier), TaskError> {
        let robot = Robot::load(&args.robot)?;
        let motion = Motion::load(&args.motion, &robot)?;
        let modifier = Modifier::new(&robot, &motion, args.params(&robot)?)?;
        Ok((robot, modifier))
    }

    fn build<P: Ports>(
        (robot, modifier): (Robot, Modifier),
        ports: &mut P,
    ) -> Result<ModifierTask<P>, TaskError> {
        Ok(ModifierTask {
            states: ports.subscriber(Service::MuscleState, STATE_QUEUE, Trigger::Wake)?,
            refs: ports.subscriber(Service::MuscleRef, REF_QUEUE, Trigger::Poll)?,
            targets: ports.subscriber(Service::Targets, Keep::All(16), Trigger::Wake)?,
            events: ports.subscriber(Service::MotionEvent, Keep::All(16), Trigger::Wake)?,
            out: ports.slice_publisher(Service::Corrections, modifier.corrections_len())?,
            robot,
            modifier,
            seq: 0,
            reports: Vec::new(),
            finished: Vec::new(),
        })
    }
}

impl<P: Ports> ModifierTask<P> {
    fn publish(&mut self, report: &TrialReport, ctx: &Ctx<'_>) -> Result<(), TaskError> {
        self.seq += 1;
        let mut loan = self.out.loan(self.modifier.corrections_len())?;
        let (header, payload) = loan.parts_mut();
        self.modifier.fill_corrections(header, payload)?;
        header.header.tick = ctx
            .lockstep_tick()
            .or(ctx.wake.tick.map(|t| t.index))
            .unwrap_or(0);
        header.header.seq = self.seq;
        header.header.publish_ns = ctx.now_ns();
        loan.send()?;
        let r = report;
        eprintln!(
            "modifier: trial {} ended: {} of {} cycles had a muscle state ({:.2} %{}); antagonist peak {:.1} N, mean {:.1} N; {}; {}; corrections for trial {}",
            r.trial,
            r.recorded_cycles,
            r.cycles,
            r.coverage() * 100.0,
            if r.watchdog_samples > 0 {
                format!(
                    ", {} states during the driver's watchdog left out",
                    r.watchdog_samples
                )
            } else {
                String::new()
            },
            r.peak_antagonist_tension_n,
            r.mean_antagonist_tension_n,
            r.antagonist.describe(),
            r.agonist.describe(self.robot.joint_names()),
            r.for_trial
        );
        self.reports.push(TrialLine {
            trial: r.trial,
            cycles: r.cycles,
            recorded_cycles: r.recorded_cycles,
            watchdog_samples: r.watchdog_samples,
            coverage: r.coverage(),
            antagonist_peak_n: r.peak_antagonist_tension_n,
            antagonist_mean_n: r.mean_antagonist_tension_n,
            agonist_valid: r.agonist_valid,
        });
        Ok(())
    }
}

impl<P: Ports> Task for ModifierTask<P> {
    type Summary = ModifierSummary;

    fn step(&mut self, ctx: &mut Ctx<'_>) -> Result<Flow, TaskError> {
        let mut finished = std::mem::take(&mut self.finished);
        while let Some(t) = self.targets.take()? {
            self.modifier.on_targets(&t);
        }
        // References before states: a state's cycle finds its reference filed.
        while let Some(r) = self.refs.take()? {
            self.modifier.on_ref(&r);
        }
        while let Some(s) = self.states.take()? {
            finished.extend(self.modifier.on_state(&s));
        }
        while let Some(e) = self.events.take()? {
            match self.modifier.on_event(&e) {
                Ok(r) => finished.extend(r),
                Err(err) => eprintln!("modifier: {err}"),
            }
        }
        finished.extend(self.modifier.poll(ctx.wake.now_ns));
        let mut result = Ok(());
        for r in finished.drain(..) {
            if result.is_ok() {
                result = self.publish(&r, ctx);
            }
        }
        self.finished = finished;
        result.map(|()| Flow::Continue)
    }

    fn summary(&self) -> ModifierSummary {
        ModifierSummary {
            reports: self.reports.clone(),
        }
    }
}
