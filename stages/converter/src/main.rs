//! The converter process: plays the motion at 1 kHz trial after trial, turns joint
//! references into muscle-length references with the model and the modifier's corrections.

use anyhow::{Context, Result};
use clap::Parser;
use myoflow_converter::Args;
use myoflow_converter::Converter;
use myoflow_model::{Motion, Robot};
use myoflow_runtime::{Keep, Stage, print_summary};
use myoflow_schema::{CorrectionsHeader, MotionEvent, MuscleRef, MuscleState, Service};

fn main() -> Result<()> {
    let args = Args::parse();
    let robot = Robot::load(&args.robot)?;
    let motion = Motion::load(&args.motion, &robot)?;
    let mut converter = Converter::new(&robot, &motion, args.params())?;
    let config = args
        .stage
        .config("converter", myoflow_converter::DEFAULT_SCHEDULE)?;
    let mut stage = Stage::new(config).context("starting the stage")?;
    let mut states = stage.subscriber::<MuscleState>(Service::MuscleState, Keep::Latest)?;
    let corrections =
        stage.slice_subscriber::<f64, CorrectionsHeader>(Service::Corrections, Keep::All(4))?;
    let refs = stage.publisher::<MuscleRef>(Service::MuscleRef)?;
    let events = stage.publisher::<MotionEvent>(Service::MotionEvent)?;
    let (mut seq, mut event_seq) = (0u64, 0u64);
    while let Some(wake) = stage.wait()? {
        let Some(tick) = wake.tick else { continue };
        while let Some(c) = corrections.take()? {
            match converter.apply_corrections(c.header(), c.payload()) {
                Ok(d) => eprintln!("converter: corrections {d:?}"),
                Err(e) => eprintln!("converter: corrections rejected: {e}"),
            }
        }
        states.refresh()?;
        let mut r = refs.loan()?;
        let out = converter.step(wake.now_ns, states.last(), &mut r);
        seq += 1;
        r.header.tick = tick.index;
        r.header.seq = seq;
        // Every stage stamps `publish_ns` as it sends (docs/architecture.md), so a hop is
        // transport and waiting only, the publisher's processing is its own figure.
        r.header.publish_ns = stage.now_ns();
        r.send()?;
        if let Some(mut e) = out.event {
            event_seq += 1;
            e.header.tick = tick.index;
            e.header.seq = event_seq;
            e.header.publish_ns = stage.now_ns();
            events.publish(&e)?;
        }
    }
    print_summary(
        &stage,
        &format!(
            "{{\"agonist_failures\":{},\"phase\":\"{:?}\"}}",
            converter.agonist_failures(),
            converter.phase()
        ),
    );
    Ok(())
}
