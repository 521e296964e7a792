//! The triangulation process: wakes on each stereo frame, reads it in place in shared
//! memory, and publishes the racket face centre and the shuttle in 3D.

use anyhow::{Context, Result};
use clap::Parser;
use myoflow_runtime::{Keep, Stage, print_summary};
use myoflow_schema::{FrameHeader, Service, Targets};
use myoflow_triangulation::Args;
use myoflow_triangulation::{Triangulator, TriangulatorParams};

fn main() -> Result<()> {
    let args = Args::parse();
    let mut tri = Triangulator::from_files(
        &args.calibration,
        &args.robot,
        TriangulatorParams::default(),
    )?;
    let config = args
        .stage
        .config("triangulation", myoflow_triangulation::DEFAULT_SCHEDULE)?;
    let mut stage = Stage::new(config).context("starting the stage")?;
    let frames = stage.slice_subscriber::<u8, FrameHeader>(Service::StereoFrame, Keep::Latest)?;
    stage.wake_on(&frames)?;
    let targets = stage.publisher::<Targets>(Service::Targets)?;
    let (mut seq, mut racket_seen, mut shuttle_seen, mut failures) = (0u64, 0u64, 0u64, 0u64);
    while let Some(wake) = stage.wait()? {
        // Only the newest frame matters: vision that falls behind skips, never queues.
        let Some(frame) = frames.take_latest()? else {
            continue;
        };
        let mut out = targets.loan()?;
        if let Err(e) = tri.step_payload(frame.header(), frame.payload(), &mut out) {
            failures += 1;
            if failures == 1 || failures % 30 == 0 {
                eprintln!("triangulation: {e} ({failures} frames failed)");
            }
        }
        racket_seen += u64::from(out.racket.valid != 0);
        shuttle_seen += u64::from(out.shuttle.valid != 0);
        seq += 1;
        // Lockstep: stamped with the tick it ran at; real time: the frame's own tick.
        out.header.tick = stage.lockstep_tick().unwrap_or(frame.header().header.tick);
        out.header.seq = seq;
        out.header.publish_ns = wake.now_ns.max(stage.now_ns());
        out.send()?;
    }
    print_summary(
        &stage,
        &format!(
            "{{\"frames\":{seq},\"racket_seen\":{racket_seen},\"shuttle_seen\":{shuttle_seen},\"failed\":{failures}}}"
        ),
    );
    Ok(())
}
