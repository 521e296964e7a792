//! The fake hardware as a stage: the plant and the world at 1 kHz, driven by the motor
//! driver's commands; sensor readings back to the driver, world state to the fake camera.
//! Like real motor boards it latches each command when it arrives (it wakes on them) and
//! samples on its own 1 kHz clock. One definition for the process (`main.rs`) and the
//! in-process runner.

use crate::{Args, DEFAULT_SCHEDULE, FakeHardware, LastCommand, TrialOutcome};
use myoflow_model::{Motion, Robot};
use myoflow_runtime::{
    Ctx, ExitCause, Flow, Keep, Ports, Reader, Schedule, Sendable, StageArgs, StageDef, Task,
    TaskError, Trigger, Writer, is_lockstep,
};
use myoflow_schema::{Header, MotionEvent, MotorCommand, SensorReading, Service, WorldState};
use serde::Serialize;

/// The most missed periods the plant runs after a stall: the motor driver's reading queue.
/// A longer stall is a fault of its own (the driver's watchdog has tripped meanwhile); its
/// older periods are skipped and counted in the stage's `deadline_misses`.
const MAX_CATCH_UP: u64 = 63;

/// The fake-hardware stage (`myoflow-fake-hardware`).
pub struct FakeHardwareStage;

/// The plant and world with their ports.
pub struct FakeHardwareTask<P: Ports> {
    hw: FakeHardware,
    commands: P::Sub<MotorCommand>,
    events: P::Sub<MotionEvent>,
    sensors: P::Pub<SensorReading>,
    world: P::Pub<WorldState>,
    /// The sample period, ns.
    period_ns: u64,
    /// Periods the plant may run after a stall (0 in lockstep).
    catch_up_limit: u64,
    seq: u64,
    rejected: u64,
}

/// The fake hardware's part of its summary line.
#[derive(Debug, Serialize)]
pub struct FakeHardwareSummary {
    /// Every trial's outcome (hit or miss, the racket's closest approach).
    pub trials: Vec<TrialOutcome>,
    /// The last command the boards took (the driver's safe stop, normally).
    pub last_command: Option<LastCommand>,
    /// Commands the boards refused.
    pub rejected_commands: u64,
}

impl StageDef for FakeHardwareStage {
    type Args = Args;
    type Prepared = (FakeHardware, Motion);
    type Task<P: Ports> = FakeHardwareTask<P>;
    const NAME: &'static str = "fake-hardware";
    const SCHEDULE: Schedule = DEFAULT_SCHEDULE;

    fn stage_args(args: &Args) -> &StageArgs {
        &args.stage
    }

    /// Builds (and so validates) the plant and the world before `--check` returns.
    fn prepare(args: &Args) -> Result<(FakeHardware, Motion), TaskError> {
        let robot = Robot::load(&args.robot)?;
        let motion = Motion::load(&args.motion, &robot)?;
        let scene = args.scene()?;
        Ok((FakeHardware::new(robot, scene, args.seed)?, motion))
    }

    fn build<P: Ports>(
        (mut hw, motion): (FakeHardware, Motion),
        ports: &mut P,
    ) -> Result<FakeHardwareTask<P>, TaskError> {
        // After the stage exists (it handles SIGTERM during the slow settling).
        hw.settle_at_start_of(&motion)?;
        let period_ns = ports.config().schedule.period_ns();
        // Lockstep's simulated time does not stall: a missed tick there is a restart's gap,
        // not samples the boards took.
        let catch_up_limit = if is_lockstep(ports.config()) {
            0
        } else {
            MAX_CATCH_UP
        };
        Ok(FakeHardwareTask {
            hw,
            commands: ports.subscriber(Service::MotorCommand, Keep::Latest, Trigger::Wake)?,
            events: ports.subscriber(Service::MotionEvent, Keep::All(16), Trigger::Poll)?,
            sensors: ports.publisher(Service::SensorReading)?,
            world: ports.publisher(Service::WorldState)?,
            period_ns,
            catch_up_limit,
            seq: 0,
            rejected: 0,
        })
    }
}

impl<P: Ports> FakeHardwareTask<P> {
    /// Latches the newest command, if one came.
    fn latch_new(&mut self) -> Result<(), TaskError> {
        if self.commands.refresh()?
            && let Some(c) = self.commands.last()
            && let Err(e) = self.hw.latch(c)
        {
            self.rejected += 1;
            eprintln!("fake hardware: {e}");
        }
        Ok(())
    }
}

impl<P: Ports> Task for FakeHardwareTask<P> {
    type Summary = FakeHardwareSummary;

    fn step(&mut self, ctx: &mut Ctx<'_>) -> Result<Flow, TaskError> {
        let Some(tick) = ctx.wake.tick else {
            // A command between two samples: the boards take it now.
            self.latch_new()?;
            return Ok(Flow::Continue);
        };
        while let Some(e) = self.events.take()? {
            self.hw.on_motion_event(&e);
        }
        self.commands.refresh()?;
        // Real boards sample on their own clock, at each deadline, whatever the computer
        // does: after a stall that made this process miss deadlines, the plant runs the
        // periods it missed and sends each sample, stamped with its deadline, so the plant's
        // time stays the clock's and the driver and modifier get every sample (1 kHz
        // real-time runs on this VM miss ~0.1 % of deadlines to vCPU stalls of up to 10 ms).
        for behind in (0..=tick.missed.min(self.catch_up_limit)).rev() {
            let sample_ns = tick
                .deadline_ns
                .saturating_sub(behind.saturating_mul(self.period_ns));
            let mut s = self.sensors.loan()?;
            let mut w = self.world.loan()?;
            if let Err(e) = self
                .hw
                .step(sample_ns, self.commands.last(), &mut s, &mut w)
            {
                eprintln!("fake hardware: {e}");
            }
            self.seq += 1;
            for h in [&mut s.header, &mut w.header] {
                *h = Header {
                    tick: tick.index,
                    seq: self.seq,
                    publish_ns: ctx.now_ns(),
                    trace: h.trace,
                };
            }
            s.send()?;
            w.send()?;
        }
        Ok(Flow::Continue)
    }

    /// The motor driver's safe stop may have come after the last sample: the boards take it.
    fn shutdown(&mut self, _ctx: &mut Ctx<'_>, _cause: ExitCause) -> Result<(), TaskError> {
        self.latch_new()
    }

    fn summary(&self) -> FakeHardwareSummary {
        FakeHardwareSummary {
            trials: self.hw.outcomes().to_vec(),
            last_command: self.hw.last_command(),
            rejected_commands: self.rejected,
        }
    }
}
