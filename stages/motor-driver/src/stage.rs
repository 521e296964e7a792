//! The motor driver as a stage: Eq. (2) on each sensor reading as it arrives, through a
//! hardware backend; muscle state to the converter and modifier. Its shutdown is the safe
//! stop: the offset tensions, commanded on every way out (the process executor runs it after
//! a stop signal, an error, a panic, a backend that stays broken). One definition for the
//! process (`main.rs`) and the in-process runner.

use crate::{
    Args, Backend, BackendError, DEFAULT_SCHEDULE, Fault, FaultKind, MotorBackend, MotorDriver,
    Pace, ReadingWatch,
};
use myoflow_model::Robot;
use myoflow_runtime::{
    Ctx, ErrorThrottle, ExitCause, Flow, Keep, Ports, Reader, Schedule, Sendable, StageArgs,
    StageDef, Task, TaskError, Trigger, Wake, Writer, is_lockstep,
};
use myoflow_schema::{Header, MotorCommand, MuscleRef, MuscleState, SensorReading, Service};
use serde::Serialize;
use std::time::{Duration, Instant};

/// Readings the driver can fall behind by, oldest first: 64 ms of board samples at 1 kHz,
/// longer than the stalls this machine's vCPUs show (up to ~10 ms). Beyond it the oldest are
/// dropped and counted (the stage's `dropped.sensor_reading`).
const READING_QUEUE: Keep = Keep::All(64);

/// How long the safe stop waits for the boards to confirm it: many board samples.
const ACK_TIMEOUT: Duration = Duration::from_millis(100);

/// The fake motor boards: commands out and readings in over the pipeline's services.
pub struct FakeBackend<P: Ports> {
    commands: P::Pub<MotorCommand>,
    readings: P::Sub<SensorReading>,
    /// `--inject-fault backend@N`: receiving fails from then on.
    broken: bool,
}

impl<P: Ports> MotorBackend for FakeBackend<P> {
    fn send(&mut self, cmd: &MotorCommand) -> Result<(), BackendError> {
        self.commands
            .publish(cmd)
            .map_err(|e| BackendError::Transport {
                backend: "fake",
                detail: "publishing the motor command".into(),
                source: Some(Box::new(e)),
            })
    }

    fn receive(&mut self, out: &mut SensorReading) -> Result<bool, BackendError> {
        if self.broken {
            return Err(BackendError::Disconnected {
                backend: "fake",
                detail: "injected fault: no readings".into(),
            });
        }
        let next = self.readings.take().map_err(|e| BackendError::Transport {
            backend: "fake",
            detail: "reading the sensor readings".into(),
            source: Some(Box::new(e)),
        })?;
        Ok(next.is_some_and(|r| {
            *out = *r;
            true
        }))
    }
}

/// The motor-driver stage (`myoflow-motor-driver`).
pub struct MotorDriverStage;

/// What the driver's command line sets beyond the law.
pub struct DriverSetup {
    driver: MotorDriver,
    reading_timeout_ns: u64,
    backend_failure_ns: u64,
    fault: Option<Fault>,
}

/// The driver, its backend and its ports.
pub struct MotorDriverTask<P: Ports> {
    driver: MotorDriver,
    backend: FakeBackend<P>,
    refs: P::Sub<MuscleRef>,
    states: P::Pub<MuscleState>,
    readings: SensorReading,
    /// What the driver steps on when the readings stopped: no muscle (offset tensions).
    no_reading: SensorReading,
    cmd: MotorCommand,
    watch: ReadingWatch,
    seq: u64,
    backend_errors: ErrorThrottle,
    /// Since when (pipeline clock, ns) every backend call failed; None while it works.
    failing_since_ns: Option<u64>,
    backend_failure_ns: u64,
    fault: Option<Fault>,
    lockstep: bool,
    safe_stop: Option<SafeStop>,
}

/// How the safe stop went.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct SafeStop {
    /// What ended the loop: finished, error or panic.
    pub cause: &'static str,
    /// The offset-tension command went out.
    pub sent: bool,
    /// The boards confirmed it (real time; null in lockstep or when not sent).
    pub acknowledged: Option<bool>,
}

/// The motor driver's part of its summary line.
#[derive(Debug, Serialize)]
pub struct MotorDriverSummary {
    pub rejected_references: u64,
    pub backend_errors: u64,
    /// Gaps in the readings longer than the reading timeout.
    pub reading_timeouts: u64,
    pub safe_stop: Option<SafeStop>,
}

impl StageDef for MotorDriverStage {
    type Args = Args;
    type Prepared = (DriverSetup, Backend);
    type Task<P: Ports> = MotorDriverTask<P>;
    const NAME: &'static str = "motor-driver";
    const SCHEDULE: Schedule = DEFAULT_SCHEDULE;

    fn stage_args(args: &Args) -> &StageArgs {
        &args.stage
    }

    fn prepare(args: &Args) -> Result<(DriverSetup, Backend), TaskError> {
        let robot = Robot::load(&args.robot)?;
        let params = args.params();
        let setup = DriverSetup {
            driver: MotorDriver::new(&robot, params)?,
            reading_timeout_ns: params.reading_timeout_ns,
            backend_failure_ns: args.backend_failure_ms.saturating_mul(1_000_000),
            fault: args.inject_fault,
        };
        Ok((setup, args.backend))
    }

    fn build<P: Ports>(
        (setup, backend): (DriverSetup, Backend),
        ports: &mut P,
    ) -> Result<MotorDriverTask<P>, TaskError> {
        let refs = ports.subscriber(Service::MuscleRef, Keep::Latest, Trigger::Poll)?;
        let states = ports.publisher(Service::MuscleState)?;
        let backend = match backend {
            Backend::Fake => FakeBackend {
                commands: ports.publisher(Service::MotorCommand)?,
                // The boards' sample clock drives the loop: wake on every reading.
                readings: ports.subscriber(Service::SensorReading, READING_QUEUE, Trigger::Wake)?,
                broken: false,
            },
        };
        Ok(MotorDriverTask {
            driver: setup.driver,
            backend,
            refs,
            states,
            readings: SensorReading::zeroed(),
            no_reading: SensorReading::zeroed(),
            cmd: MotorCommand::zeroed(),
            watch: ReadingWatch::new(setup.reading_timeout_ns),
            seq: 0,
            backend_errors: ErrorThrottle::new("motor driver", 1000),
            failing_since_ns: None,
            backend_failure_ns: setup.backend_failure_ns,
            fault: setup.fault,
            lockstep: is_lockstep(ports.config()),
            safe_stop: None,
        })
    }
}

impl<P: Ports> MotorDriverTask<P> {
    /// Eq. (2) on the current reading (or on none, when the readings stopped): command and
    /// muscle state out.
    fn control(&mut self, ctx: &mut Ctx<'_>, wake: &Wake, pace: Pace) -> Result<(), TaskError> {
        self.seq += 1;
        self.inject(self.seq)?;
        let reading = match pace {
            Pace::SensorTimeout => &self.no_reading,
            _ => &self.readings,
        };
        self.refs.refresh()?;
        let mut state = self.states.loan()?;
        let report = self.driver.step(
            wake.now_ns,
            self.refs.last(),
            reading,
            &mut self.cmd,
            &mut state,
        );
        let tick = ctx.lockstep_tick().unwrap_or(self.seq);
        self.cmd.header.tick = tick;
        self.cmd.header.seq = self.seq;
        // Stamped as it is sent, like every stage's `publish_ns` (the step used the wake-up).
        let sent_ns = ctx.now_ns();
        self.cmd.header.publish_ns = sent_ns;
        state.header = Header {
            tick,
            seq: self.seq,
            publish_ns: sent_ns,
            trace: state.header.trace,
        };
        let sent = self.backend.send(&self.cmd);
        ctx.set_health(report.mode.health());
        state.send()?;
        match sent {
            Ok(()) => Ok(()),
            Err(e) => self.backend_failed(&e, wake.now_ns),
        }
    }

    /// Counts and (throttled) prints a backend failure; one that lasts longer than
    /// `--backend-failure-ms` ends the loop with an error (and so in the safe stop).
    fn backend_failed(&mut self, e: &BackendError, now_ns: u64) -> Result<(), TaskError> {
        self.backend_errors.report(e);
        let since = *self.failing_since_ns.get_or_insert(now_ns);
        if now_ns.saturating_sub(since) > self.backend_failure_ns {
            return Err(format!(
                "the motor backend failed on every cycle for {} ms: {e}",
                (now_ns - since) / 1_000_000
            )
            .into());
        }
        Ok(())
    }

    /// Whether a reading confirming command `seq` (`command_seq`) came within
    /// [`ACK_TIMEOUT`].
    fn await_ack(&mut self, seq: u64) -> bool {
        let until = Instant::now() + ACK_TIMEOUT;
        while Instant::now() < until {
            while let Ok(true) = self.backend.receive(&mut self.readings) {
                if self.readings.command_seq >= seq {
                    return true;
                }
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        false
    }

    fn inject(&mut self, step: u64) -> Result<(), TaskError> {
        match self.fault {
            Some(f) if f.at_step == step => match f.kind {
                FaultKind::Panic => panic!("motor driver: injected panic at step {step}"),
                FaultKind::Error => {
                    return Err(format!("motor driver: injected error at step {step}").into());
                }
                FaultKind::Backend => self.backend.broken = true,
            },
            _ => {}
        }
        Ok(())
    }
}

impl<P: Ports> Task for MotorDriverTask<P> {
    type Summary = MotorDriverSummary;

    /// One wake-up: Eq. (2) on each reading that came since the last, oldest first (one,
    /// normally; several after a stall, bounded by the reading queue), or the watchdog's
    /// step when none came in time.
    fn step(&mut self, ctx: &mut Ctx<'_>) -> Result<Flow, TaskError> {
        let wake = ctx.wake;
        let mut stepped = false;
        loop {
            let fresh = match self.backend.receive(&mut self.readings) {
                Ok(fresh) => {
                    self.failing_since_ns = None;
                    fresh && self.readings.count > 0
                }
                Err(e) => {
                    self.backend_failed(&e, wake.now_ns)?;
                    false
                }
            };
            if stepped && !fresh {
                return Ok(Flow::Continue);
            }
            let pace = self.watch.on_wake(wake.now_ns, fresh);
            if pace == Pace::Wait {
                return Ok(Flow::Continue);
            }
            self.control(ctx, &wake, pace)?;
            if pace == Pace::SensorTimeout {
                return Ok(Flow::Continue);
            }
            stepped = true;
        }
    }

    /// Offset tensions for every muscle, whatever ended the loop.
    fn shutdown(&mut self, ctx: &mut Ctx<'_>, cause: ExitCause) -> Result<(), TaskError> {
        self.driver.shutdown(&mut self.cmd);
        let seq = self.seq + 1;
        self.cmd.header.seq = seq;
        self.cmd.header.publish_ns = ctx.now_ns();
        let sent = match self.backend.send(&self.cmd) {
            Ok(()) => true,
            Err(e) => {
                eprintln!("motor driver: safe stop not delivered: {e}");
                false
            }
        };
        // In real time, stay until the boards report that they took it: a process that
        // exits at once can take the command with it before the boards read it. Lockstep
        // runs have no boards stepping any more (the clock has stopped): no wait there.
        let acknowledged = (sent && !self.lockstep).then(|| self.await_ack(seq));
        if acknowledged == Some(false) {
            eprintln!(
                "motor driver: the boards did not confirm the safe stop within {} ms",
                ACK_TIMEOUT.as_millis()
            );
        }
        self.safe_stop = Some(SafeStop {
            cause: cause.as_str(),
            sent,
            acknowledged,
        });
        Ok(())
    }

    fn summary(&self) -> MotorDriverSummary {
        MotorDriverSummary {
            rejected_references: self.driver.rejected_references(),
            backend_errors: self.backend_errors.count(),
            reading_timeouts: self.watch.timeouts(),
            safe_stop: self.safe_stop,
        }
    }
}
