//! The camera as a stage: a stereo pair per tick (30 Hz) from the fake renderer, the eye
//! cameras (V4L2) or recordings, written straight into a loaned slice. One definition for
//! the process (`main.rs`) and the in-process runner.

use crate::{Args, CaptureStatus, DEFAULT_SCHEDULE, FrameLayout, FrameSource, SourceConfig, open};
use myoflow_runtime::{
    Ctx, Flow, Keep, Ports, Reader, Schedule, Sendable, SliceLoanMut, SliceWriter, StageArgs,
    StageDef, Task, TaskError, Trigger, UninitSliceLoan,
};
use myoflow_schema::{FrameHeader, Service, WorldState};
use serde::Serialize;
use std::mem::MaybeUninit;

/// The camera stage (`myoflow-camera`).
pub struct CameraStage;

/// The source with its ports.
pub struct CameraTask<P: Ports> {
    source: Box<dyn FrameSource>,
    layout: FrameLayout,
    frames: P::SlicePub<u8, FrameHeader>,
    /// The fake source's world (None for the other sources).
    world: Option<P::Sub<WorldState>>,
    seq: u64,
    errors: u64,
}

/// The camera's part of its summary line.
#[derive(Debug, Serialize)]
pub struct CameraSummary {
    /// Stereo pairs published.
    pub frames: u64,
    /// Captures that failed (the source reopens the camera).
    pub failed_captures: u64,
}

impl StageDef for CameraStage {
    type Args = Args;
    type Prepared = SourceConfig;
    type Task<P: Ports> = CameraTask<P>;
    const NAME: &'static str = "camera";
    const SCHEDULE: Schedule = DEFAULT_SCHEDULE;

    fn stage_args(args: &Args) -> &StageArgs {
        &args.stage
    }

    fn prepare(args: &Args) -> Result<SourceConfig, TaskError> {
        let config = args.source_config()?;
        if args.stage.check {
            // Opening the source reads and validates its files (calibration, robot,
            // recordings); otherwise it opens after the stage exists, which installs the
            // SIGTERM handling before the slow start-up.
            open(&config)?;
        }
        Ok(config)
    }

    fn build<P: Ports>(config: SourceConfig, ports: &mut P) -> Result<CameraTask<P>, TaskError> {
        let source = open(&config)?;
        let layout = source.layout();
        let frames = ports.slice_publisher(Service::StereoFrame, layout.frame_bytes())?;
        // Frames at 30 Hz from the newest 1 kHz state: the states between two frames are
        // passed over on purpose, counted as superseded, not lost.
        let world = if source.wants_world() {
            Some(ports.subscriber(Service::WorldState, Keep::Sampled, Trigger::Poll)?)
        } else {
            None
        };
        Ok(CameraTask {
            source,
            layout,
            frames,
            world,
            seq: 0,
            errors: 0,
        })
    }
}

impl<P: Ports> Task for CameraTask<P> {
    type Summary = CameraSummary;

    fn step(&mut self, ctx: &mut Ctx<'_>) -> Result<Flow, TaskError> {
        let Some(tick) = ctx.wake.tick else {
            return Ok(Flow::Continue);
        };
        if let Some(w) = self.world.as_mut() {
            w.refresh()?;
            match w.last() {
                Some(state) => self.source.set_world(state),
                None => return Ok(Flow::Continue),
            }
        }
        // Uninitialised: a source writes the whole frame, so zeroing 3.1 MB first (what
        // `loan` does) would be a memset per frame for nothing.
        let mut loan = self.frames.loan_uninit(self.layout.frame_bytes())?;
        let (header, payload) = loan.parts_mut();
        let payload: *mut [MaybeUninit<u8>] = payload;
        // SAFETY: the loaned bytes live in a shared-memory mapping that the kernel zero-filled
        // when iceoryx2 created it and that only ever holds bytes written since (in process:
        // a zeroed buffer), so every byte is initialised and `u8` has no invalid values (as
        // in bench/src/transport/raw.rs). The borrow ends with this statement.
        let status = self.source.capture(
            ctx.wake.now_ns,
            unsafe { &mut *(payload as *mut [u8]) },
            header,
        );
        match status {
            Ok(CaptureStatus::Frame) => {
                // SAFETY: as above, every byte of the payload is initialised (and a source
                // that returns `Frame` has written all of it).
                let mut loan = unsafe { loan.assume_init() };
                let header = loan.header_mut();
                self.seq += 1;
                header.header.tick = tick.index;
                header.header.seq = self.seq;
                header.header.publish_ns = ctx.now_ns();
                loan.send()?;
            }
            Ok(CaptureStatus::Waiting) => {}
            Ok(CaptureStatus::EndOfStream) => {
                eprintln!("camera: end of the recording after {} frames", self.seq);
                return Ok(Flow::Stop);
            }
            Err(e) => {
                // A camera that disappears is reported and reopened by the source.
                self.errors += 1;
                if self.errors == 1 || self.errors % 30 == 0 {
                    eprintln!("camera: {e} ({} failed captures)", self.errors);
                }
            }
        }
        Ok(Flow::Continue)
    }

    fn shutdown(
        &mut self,
        _ctx: &mut Ctx<'_>,
        _cause: myoflow_runtime::ExitCause,
    ) -> Result<(), TaskError> {
        if self.seq == 0 && self.errors > 0 {
            return Err("no frame captured".into());
        }
        Ok(())
    }

    fn summary(&self) -> CameraSummary {
        CameraSummary {
            frames: self.seq,
            failed_captures: self.errors,
        }
    }
}
