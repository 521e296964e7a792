//! The motor-driver process: Eq. (2) at 1 kHz on the newest reference, through a hardware
//! backend; muscle state to the converter and modifier. On SIGINT/SIGTERM it commands the
//! offset tensions before it exits.

use anyhow::{Context, Result};
use clap::Parser;
use myoflow_model::Robot;
use myoflow_motor_driver::{Args, Backend};
use myoflow_motor_driver::{BackendError, MotorBackend, MotorDriver};
use myoflow_runtime::{Keep, Publisher, Stage, Subscriber, print_summary};
use myoflow_schema::{Header, MotorCommand, MuscleRef, MuscleState, SensorReading, Service};

/// The fake motor boards: commands out and readings in over the pipeline's services.
struct FakeBackend {
    commands: Publisher<MotorCommand>,
    readings: Subscriber<SensorReading>,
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
        let fresh = self
            .readings
            .refresh()
            .map_err(|e| BackendError::Transport {
                backend: "fake",
                detail: "reading the sensor readings".into(),
                source: Some(Box::new(e)),
            })?;
        if let Some(r) = self.readings.last() {
            *out = *r;
        }
        Ok(fresh)
    }
}

fn main() -> Result<()> {
    let args = Args::parse();
    let robot = Robot::load(&args.robot)?;
    let mut driver = MotorDriver::new(&robot, args.params())?;
    let config = args
        .stage
        .config("motor-driver", myoflow_motor_driver::DEFAULT_SCHEDULE)?;
    let mut stage = Stage::new(config).context("starting the stage")?;
    let mut refs = stage.subscriber::<MuscleRef>(Service::MuscleRef, Keep::Latest)?;
    let states = stage.publisher::<MuscleState>(Service::MuscleState)?;
    let mut backend: Box<dyn MotorBackend> = match args.backend {
        Backend::Fake => Box::new(FakeBackend {
            commands: stage.publisher::<MotorCommand>(Service::MotorCommand)?,
            readings: stage.subscriber::<SensorReading>(Service::SensorReading, Keep::Latest)?,
        }),
    };
    let mut readings = SensorReading::zeroed();
    let mut cmd = MotorCommand::zeroed();
    let mut have_readings = false;
    let mut seq = 0u64;
    let mut backend_errors = 0u64;
    while let Some(wake) = stage.wait()? {
        let Some(tick) = wake.tick else { continue };
        match backend.receive(&mut readings) {
            Ok(_) => have_readings |= readings.count > 0,
            Err(e) => {
                backend_errors += 1;
                eprintln!("motor driver: {e}");
            }
        }
        if !have_readings {
            continue; // nothing to control yet: the boards have not reported
        }
        refs.refresh()?;
        let mut state = states.loan()?;
        let report = driver.step(wake.now_ns, refs.last(), &readings, &mut cmd, &mut state);
        seq += 1;
        cmd.header.tick = tick.index;
        cmd.header.seq = seq;
        state.header = Header {
            tick: tick.index,
            seq,
            publish_ns: wake.now_ns,
            trace: state.header.trace,
        };
        if let Err(e) = backend.send(&cmd) {
            backend_errors += 1;
            eprintln!("motor driver: {e}");
        }
        stage.set_health(report.mode.health());
        state.send()?;
    }
    // Safe stop: every muscle at its offset tension.
    driver.shutdown(&mut cmd);
    cmd.header.seq = seq + 1;
    cmd.header.publish_ns = stage.now_ns();
    let _ = backend.send(&cmd);
    print_summary(
        &stage,
        &format!(
            "{{\"rejected_references\":{},\"backend_errors\":{backend_errors}}}",
            driver.rejected_references()
        ),
    );
    Ok(())
}
