//! The camera process: a stereo pair per tick (30 Hz) from the fake renderer, the eye
//! cameras (V4L2) or recordings, written straight into a loaned iceoryx2 slice.

use anyhow::{Context, Result, bail};
use clap::{Parser, ValueEnum};
use myoflow_camera::{CaptureStatus, Device, SourceConfig, open};
use myoflow_runtime::{Keep, Schedule, Stage, StageArgs, print_summary};
use myoflow_schema::{FrameHeader, Service, WorldState};
use std::path::PathBuf;
use std::time::Duration;

#[derive(Clone, Copy, ValueEnum)]
enum Source {
    Fake,
    V4l2,
    File,
}

#[derive(Parser)]
#[command(about = "Camera stage: stereo frames into shared memory")]
struct Args {
    #[command(flatten)]
    stage: StageArgs,
    #[arg(long, value_enum)]
    source: Source,
    /// fake: robot description (racket size).
    #[arg(long)]
    robot: Option<PathBuf>,
    /// fake: the stereo calibration to render with.
    #[arg(long)]
    calibration: Option<PathBuf>,
    /// fake: pixel-noise seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// fake: blur the racket along its image velocity.
    #[arg(long)]
    motion_blur: bool,
    /// v4l2: device path or index; file: video or image sequence (e.g. dir/left_%04d.png).
    #[arg(long)]
    left: Option<String>,
    #[arg(long)]
    right: Option<String>,
    /// file: start again at the end.
    #[arg(long = "loop")]
    loop_: bool,
}

fn device(s: &str) -> Device {
    s.parse()
        .map(Device::Index)
        .unwrap_or_else(|_| Device::Path(s.into()))
}

fn source_config(a: &Args) -> Result<SourceConfig> {
    let need = |v: &Option<String>, name: &str| {
        v.clone()
            .with_context(|| format!("--source needs --{name}"))
    };
    Ok(match a.source {
        Source::Fake => SourceConfig::Fake {
            calibration: a
                .calibration
                .clone()
                .context("--source fake needs --calibration")?,
            robot: a.robot.clone().context("--source fake needs --robot")?,
            seed: a.seed,
            motion_blur: a.motion_blur,
        },
        Source::V4l2 => SourceConfig::V4l2 {
            left: device(&need(&a.left, "left")?),
            right: device(&need(&a.right, "right")?),
        },
        Source::File => SourceConfig::File {
            left: need(&a.left, "left")?.into(),
            right: need(&a.right, "right")?.into(),
            loop_: a.loop_,
        },
    })
}

fn main() -> Result<()> {
    let args = Args::parse();
    let source_config = source_config(&args)?;
    let config = args.stage.config(
        "camera",
        Schedule::Periodic {
            period: Duration::from_nanos(33_333_333),
        },
    )?;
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
        let mut loan = frames.loan(layout.frame_bytes())?;
        let (header, payload) = loan.parts_mut();
        match source.capture(wake.now_ns, payload, header) {
            Ok(CaptureStatus::Frame) => {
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
