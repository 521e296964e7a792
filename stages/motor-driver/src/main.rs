//! The motor-driver process: Eq. (2) on each sensor reading as it arrives, through a hardware
//! backend; muscle state to the converter and modifier. Its loop runs under the runtime's
//! guard, so the offset tensions are commanded on every way out: a stop signal, an error, a
//! panic, a backend that stays broken.

use anyhow::{Context, Result, bail};
use clap::Parser;
use myoflow_model::Robot;
use myoflow_motor_driver::{Args, Backend, Fault, FaultKind, Pace, ReadingWatch};
use myoflow_motor_driver::{BackendError, MotorBackend, MotorDriver};
use myoflow_runtime::{
    ErrorThrottle, ExitCause, Keep, Publisher, Stage, Subscriber, Wake, print_summary, run_guarded,
};
use myoflow_schema::{Header, MotorCommand, MuscleRef, MuscleState, SensorReading, Service};
use std::time::{Duration, Instant};

/// The fake motor boards: commands out and readings in over the pipeline's services.
struct FakeBackend {
    commands: Publisher<MotorCommand>,
    readings: Subscriber<SensorReading>,
    /// `--inject-fault backend@N`: receiving fails from then on.
    broken: bool,
}

impl MotorBackend for FakeBackend {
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

/// Everything the loop and its safe stop share.
struct DriverLoop {
    stage: Stage,
    driver: MotorDriver,
    backend: FakeBackend,
    refs: Subscriber<MuscleRef>,
    states: Publisher<MuscleState>,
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
}

/// Readings the driver can fall behind by, oldest first: 64 ms of board samples at 1 kHz,
/// longer than the stalls this machine's vCPUs show (up to ~10 ms). Beyond it the oldest are
/// dropped and counted (the stage's `dropped.sensor_reading`).
const READING_QUEUE: Keep = Keep::All(64);

/// How long the safe stop waits for the boards to confirm it: many board samples.
const ACK_TIMEOUT: Duration = Duration::from_millis(100);

impl DriverLoop {
    fn run(&mut self) -> Result<()> {
        while let Some(wake) = self.stage.wait()? {
            self.cycle(&wake)?;
        }
        Ok(())
    }

    /// One wake-up: Eq. (2) on each reading that came since the last, oldest first (one,
    /// normally; several after a stall, bounded by the reading queue), or the watchdog's
    /// step when none came in time.
    fn cycle(&mut self, wake: &Wake) -> Result<()> {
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
                return Ok(());
            }
            let pace = self.watch.on_wake(wake.now_ns, fresh);
            if pace == Pace::Wait {
                return Ok(());
            }
            self.control(wake, pace)?;
            if pace == Pace::SensorTimeout {
                return Ok(());
            }
            stepped = true;
        }
    }

    /// Eq. (2) on the current reading (or on none, when the readings stopped): command and
    /// muscle state out.
    fn control(&mut self, wake: &Wake, pace: Pace) -> Result<()> {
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
        let tick = self.stage.lockstep_tick().unwrap_or(self.seq);
        self.cmd.header.tick = tick;
        self.cmd.header.seq = self.seq;
        state.header = Header {
            tick,
            seq: self.seq,
            publish_ns: wake.now_ns,
            trace: state.header.trace,
        };
        // Stamped as it is sent, like every stage's `publish_ns` (the step used the wake-up).
        let sent_ns = self.stage.now_ns();
        self.cmd.header.publish_ns = sent_ns;
        state.header.publish_ns = sent_ns;
        let sent = self.backend.send(&self.cmd);
        self.stage.set_health(report.mode.health());
        state.send()?;
        match sent {
            Ok(()) => Ok(()),
            Err(e) => self.backend_failed(&e, wake.now_ns),
        }
    }

    /// Counts and (throttled) prints a backend failure; one that lasts longer than
    /// `--backend-failure-ms` ends the loop with an error (and so in the safe stop).
    fn backend_failed(&mut self, e: &BackendError, now_ns: u64) -> Result<()> {
        self.backend_errors.report(e);
        let since = *self.failing_since_ns.get_or_insert(now_ns);
        if now_ns.saturating_sub(since) > self.backend_failure_ns {
            bail!(
                "the motor backend failed on every cycle for {} ms: {e}",
                (now_ns - since) / 1_000_000
            );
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

    fn inject(&mut self, step: u64) -> Result<()> {
        match self.fault {
            Some(f) if f.at_step == step => match f.kind {
                FaultKind::Panic => panic!("motor driver: injected panic at step {step}"),
                FaultKind::Error => bail!("motor driver: injected error at step {step}"),
                FaultKind::Backend => self.backend.broken = true,
            },
            _ => {}
        }
        Ok(())
    }

    /// Offset tensions for every muscle, whatever ended the loop, then the summary.
    fn safe_stop(&mut self, cause: ExitCause) {
        self.driver.shutdown(&mut self.cmd);
        let seq = self.seq + 1;
        self.cmd.header.seq = seq;
        self.cmd.header.publish_ns = self.stage.now_ns();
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
        print_summary(
            &self.stage,
            &format!(
                "{{\"rejected_references\":{},\"backend_errors\":{},\"reading_timeouts\":{},\
                 \"safe_stop\":{{\"cause\":\"{}\",\"sent\":{sent},\"acknowledged\":{}}}}}",
                self.driver.rejected_references(),
                self.backend_errors.count(),
                self.watch.timeouts(),
                cause.as_str(),
                acknowledged.map_or("null", |a| if a { "true" } else { "false" }),
            ),
        );
    }
}

fn main() -> Result<()> {
    let args = Args::parse();
    let robot = Robot::load(&args.robot)?;
    let params = args.params();
    let driver = MotorDriver::new(&robot, params)?;
    let config = args
        .stage
        .config("motor-driver", myoflow_motor_driver::DEFAULT_SCHEDULE)?;
    let mut stage = Stage::new(config).context("starting the stage")?;
    let refs = stage.subscriber::<MuscleRef>(Service::MuscleRef, Keep::Latest)?;
    let states = stage.publisher::<MuscleState>(Service::MuscleState)?;
    let backend = match args.backend {
        Backend::Fake => FakeBackend {
            commands: stage.publisher::<MotorCommand>(Service::MotorCommand)?,
            readings: stage.subscriber::<SensorReading>(Service::SensorReading, READING_QUEUE)?,
            broken: false,
        },
    };
    // The boards' sample clock drives the loop: wake on every reading.
    stage.wake_on(&backend.readings)?;
    let mut l = DriverLoop {
        stage,
        driver,
        backend,
        refs,
        states,
        readings: SensorReading::zeroed(),
        no_reading: SensorReading::zeroed(),
        cmd: MotorCommand::zeroed(),
        watch: ReadingWatch::new(params.reading_timeout_ns),
        seq: 0,
        backend_errors: ErrorThrottle::new("motor driver", 1000),
        failing_since_ns: None,
        backend_failure_ns: args.backend_failure_ms.saturating_mul(1_000_000),
        fault: args.inject_fault,
        lockstep: args.stage.lockstep_index.is_some(),
    };
    run_guarded(&mut l, DriverLoop::run, DriverLoop::safe_stop)
}
