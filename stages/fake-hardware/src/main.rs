//! The fake-hardware process: the plant and the world at 1 kHz, driven by the motor
//! driver's commands over iceoryx2; sensor readings back to the driver, world state to the
//! fake camera. Like real motor boards it latches each command when it arrives (it wakes on
//! them) and samples on its own 1 kHz clock. On exit it prints the trial outcomes and the
//! last command it took (the driver's safe stop, normally) in its summary line.

use anyhow::{Context, Result};
use clap::Parser;
use myoflow_fake_hardware::Args;
use myoflow_fake_hardware::FakeHardware;
use myoflow_model::{Motion, Robot};
use myoflow_runtime::{Keep, Schedule, Stage, print_summary};
use myoflow_schema::{Header, MotionEvent, MotorCommand, SensorReading, Service, WorldState};

/// The most missed periods the plant runs after a stall: the motor driver's reading queue.
/// A longer stall is a fault of its own (the driver's watchdog has tripped meanwhile); its
/// older periods are skipped and counted in the stage's `deadline_misses`.
const MAX_CATCH_UP: u64 = 63;

fn main() -> Result<()> {
    let args = Args::parse();
    let robot = Robot::load(&args.robot)?;
    let motion = Motion::load(&args.motion, &robot)?;
    let scene = args.scene()?;
    // Builds (and so validates) the plant and the world before `--check` returns.
    let mut hw = FakeHardware::new(robot.clone(), scene, args.seed)?;
    let config = args
        .stage
        .config("fake-hardware", myoflow_fake_hardware::DEFAULT_SCHEDULE)?;
    // The stage before the slow settling: it installs the SIGTERM handling.
    let mut stage = Stage::new(config).context("starting the stage")?;
    hw.settle_at_start_of(&motion)?;
    let mut commands = stage.subscriber::<MotorCommand>(Service::MotorCommand, Keep::Latest)?;
    let events = stage.subscriber::<MotionEvent>(Service::MotionEvent, Keep::All(16))?;
    let sensors = stage.publisher::<SensorReading>(Service::SensorReading)?;
    let world = stage.publisher::<WorldState>(Service::WorldState)?;
    stage.wake_on(&commands)?;
    let period_ns = match stage.config().schedule {
        Schedule::Periodic { period } => u64::try_from(period.as_nanos()).unwrap_or(u64::MAX),
        Schedule::Event => 0,
    };
    // Lockstep's simulated time does not stall: a missed tick there is a restart's gap, not
    // samples the boards took.
    let catch_up_limit = if args.stage.lockstep_index.is_some() {
        0
    } else {
        MAX_CATCH_UP
    };
    let mut seq = 0u64;
    let mut rejected = 0u64;
    while let Some(wake) = stage.wait()? {
        let Some(tick) = wake.tick else {
            // A command between two samples: the boards take it now.
            if commands.refresh()?
                && let Some(c) = commands.last()
                && let Err(e) = hw.latch(c)
            {
                rejected += 1;
                eprintln!("fake hardware: {e}");
            }
            continue;
        };
        while let Some(e) = events.take()? {
            hw.on_motion_event(&e);
        }
        commands.refresh()?;
        // Real boards sample on their own clock, at each deadline, whatever the computer
        // does: after a stall that made this process miss deadlines, the plant runs the
        // periods it missed and sends each sample, stamped with its deadline, so the plant's
        // time stays the clock's and the driver and modifier get every sample (1 kHz
        // real-time runs on this VM miss ~0.1 % of deadlines to vCPU stalls of up to 10 ms).
        for behind in (0..=tick.missed.min(catch_up_limit)).rev() {
            let sample_ns = tick
                .deadline_ns
                .saturating_sub(behind.saturating_mul(period_ns));
            let mut s = sensors.loan()?;
            let mut w = world.loan()?;
            if let Err(e) = hw.step(sample_ns, commands.last(), &mut s, &mut w) {
                eprintln!("fake hardware: {e}");
            }
            seq += 1;
            for h in [&mut s.header, &mut w.header] {
                *h = Header {
                    tick: tick.index,
                    seq,
                    publish_ns: stage.now_ns(),
                    trace: h.trace,
                };
            }
            s.send()?;
            w.send()?;
        }
    }
    // The motor driver's safe stop may have come after the last sample.
    if commands.refresh()?
        && let Some(c) = commands.last()
        && hw.latch(c).is_err()
    {
        rejected += 1;
    }
    let outcomes = serde_json::to_string(hw.outcomes())?;
    let last = serde_json::to_string(&hw.last_command())?;
    print_summary(
        &stage,
        &format!(
            "{{\"trials\":{outcomes},\"last_command\":{last},\"rejected_commands\":{rejected}}}"
        ),
    );
    Ok(())
}
