//! The camera process: a stereo pair per tick (30 Hz) from the fake renderer, the eye
//! cameras (V4L2) or recordings, written straight into a loaned iceoryx2 slice.

use std::mem::MaybeUninit;

use anyhow::{Context, Result, bail};
use clap::Parser;
use myoflow_camera::Args;
use myoflow_camera::{CaptureStatus, open};
use myoflow_runtime::{Keep, Stage, print_summary};
use myoflow_schema::{FrameHeader, Service, WorldState};

fn main() -> Result<()> {
    let args = Args::parse();
    let source_config = args.source_config()?;
    if args.stage.check {
        // Opening the source reads and validates its files (calibration, robot, recordings).
        open(&source_config)?;
    }
    let config = args
        .stage
        .config("camera", myoflow_camera::DEFAULT_SCHEDULE)?;
    // The stage first: it installs the SIGTERM handling before the slow start-up.
    let mut stage = Stage::new(config).context("starting the stage")?;
    let mut source = open(&source_config)?;
    let layout = source.layout();
    let frames =
        stage.slice_publisher::<u8, FrameHeader>(Service::StereoFrame, layout.frame_bytes())?;
    let mut world = if source.wants_world() {
        Some(stage.subscriber::<WorldState>(Service::WorldState, Keep::Latest)?)
    } else {
        None
    };
    let mut seq = 0u64;
    let mut errors = 0u64;
    while let Some(wake) = stage.wait()? {
        let Some(tick) = wake.tick else { continue };
        if let Some(w) = world.as_mut() {
            w.refresh()?;
            match w.last() {
                Some(state) => source.set_world(state),
                None => continue,
            }
        }
        // Uninitialised: a source writes the whole frame, so zeroing 3.1 MB first (what
        // `loan` does) would be a memset per frame for nothing.
        let mut loan = frames.loan_uninit(layout.frame_bytes())?;
        let (header, payload) = loan.parts_mut();
        let payload: *mut [MaybeUninit<u8>] = payload;
        // SAFETY: the loaned bytes live in a shared-memory mapping that the kernel zero-filled
        // when iceoryx2 created it and that only ever holds bytes written since, so every byte
        // is initialised and `u8` has no invalid values (as in bench/src/transport/raw.rs).
        // The borrow ends with this statement, before the loan is used again.
        let status = source.capture(wake.now_ns, unsafe { &mut *(payload as *mut [u8]) }, header);
        match status {
            Ok(CaptureStatus::Frame) => {
                // SAFETY: as above, every byte of the payload is initialised (and a source that
                // returns `Frame` has written all of it).
                let mut loan = unsafe { loan.assume_init() };
                let header = loan.header_mut();
                seq += 1;
                header.header.tick = tick.index;
                header.header.seq = seq;
                header.header.publish_ns = stage.now_ns();
                loan.send()?;
            }
            Ok(CaptureStatus::Waiting) => {}
            Ok(CaptureStatus::EndOfStream) => {
                eprintln!("camera: end of the recording after {seq} frames");
                break;
            }
            Err(e) => {
                // A camera that disappears is reported and reopened by the source.
                errors += 1;
                if errors == 1 || errors % 30 == 0 {
                    eprintln!("camera: {e} ({errors} failed captures)");
                }
            }
        }
    }
    if seq == 0 && errors > 0 {
        print_summary(
            &stage,
            &format!("{{\"frames\":0,\"failed_captures\":{errors}}}"),
        );
        bail!("no frame captured");
    }
    print_summary(
        &stage,
        &format!("{{\"frames\":{seq},\"failed_captures\":{errors}}}"),
    );
    Ok(())
}
