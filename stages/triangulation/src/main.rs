//! The triangulation process: wakes on each stereo frame, reads it in place in shared
//! memory, and publishes the racket face centre and the shuttle in 3D.

use anyhow::{Context, Result};
use clap::Parser;
use hdrhistogram::Histogram;
use myoflow_runtime::{Keep, Stage, monotonic_ns, print_summary};
use myoflow_schema::{FrameHeader, Service, Targets};
use myoflow_triangulation::{Args, Clock, PartCosts};
use myoflow_triangulation::{Triangulator, TriangulatorParams};

/// Longest part cost the histograms hold, ns (longer ones are clamped to it).
const MAX_COST_NS: u64 = 10_000_000_000;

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
    let timed = config.clock == myoflow_runtime::Clock::Realtime;
    if timed {
        // Real time only: lockstep runs stay free of wall-clock reads (their costs read 0).
        tri.set_clock(Clock::new(monotonic_ns));
    }
    let mut stage = Stage::new(config).context("starting the stage")?;
    // OpenCV's own thread pool sized to the CPUs this process may run on, read after the
    // stage pinned it: pinned to one (the real-time pipelines pin vision to CPU 0), worker
    // threads would only queue behind each other on that CPU.
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    opencv::core::set_num_threads(i32::try_from(threads).unwrap_or(1))
        .context("setting OpenCV's thread count")?;
    let frames = stage.slice_subscriber::<u8, FrameHeader>(Service::StereoFrame, Keep::Latest)?;
    stage.wake_on(&frames)?;
    let targets = stage.publisher::<Targets>(Service::Targets)?;
    // Allocated now: recording within the bounds never allocates.
    let histogram = || Histogram::<u64>::new_with_bounds(1, MAX_COST_NS, 3);
    let mut parts = [histogram()?, histogram()?, histogram()?, histogram()?];
    let mut step_ns = histogram()?;
    let (mut seq, mut racket_seen, mut shuttle_seen, mut failures) = (0u64, 0u64, 0u64, 0u64);
    while let Some(_wake) = stage.wait()? {
        // Only the newest frame matters: vision that falls behind skips, never queues.
        let Some(frame) = frames.take_latest()? else {
            continue;
        };
        let mut out = targets.loan()?;
        let t0 = if timed { monotonic_ns() } else { 0 };
        if let Err(e) = tri.step_payload(frame.header(), frame.payload(), &mut out) {
            failures += 1;
            if failures == 1 || failures % 30 == 0 {
                eprintln!("triangulation: {e} ({failures} frames failed)");
            }
        } else if timed {
            step_ns.saturating_record(monotonic_ns().saturating_sub(t0).max(1));
            let costs = tri.last_report().costs.as_array();
            for (h, c) in parts.iter_mut().zip(costs) {
                h.saturating_record(c.max(1));
            }
        }
        racket_seen += u64::from(out.racket.valid != 0);
        shuttle_seen += u64::from(out.shuttle.valid != 0);
        seq += 1;
        // Lockstep: stamped with the tick it ran at; real time: the frame's own tick.
        out.header.tick = stage.lockstep_tick().unwrap_or(frame.header().header.tick);
        out.header.seq = seq;
        out.header.publish_ns = stage.now_ns();
        out.send()?;
    }
    let counts = tri.counts();
    let [marker_scale, cork_scale] = tri.full_frame_scales();
    let summary = |h: &Histogram<u64>| {
        if h.is_empty() {
            "[0,0,0]".to_owned()
        } else {
            format!(
                "[{},{},{}]",
                h.value_at_quantile(0.5),
                h.value_at_quantile(0.99),
                h.max()
            )
        }
    };
    let parts_json = PartCosts::NAMES
        .iter()
        .zip(&parts)
        .map(|(name, h)| format!("\"{name}\":{}", summary(h)))
        .collect::<Vec<_>>()
        .join(",");
    print_summary(
        &stage,
        &format!(
            "{{\"frames\":{seq},\"racket_seen\":{racket_seen},\"shuttle_seen\":{shuttle_seen},\"failed\":{failures},\
             \"reacquisitions\":{{\"marker\":{},\"shuttle\":{}}},\"full_frame_scale\":{{\"marker\":{marker_scale},\"shuttle\":{cork_scale}}},\
             \"opencv_threads\":{threads},\"step_ns_p50_p99_max\":{},\"parts_ns_p50_p99_max\":{{{parts_json}}}}}",
            counts.marker_reacquisitions,
            counts.shuttle_reacquisitions,
            summary(&step_ns),
        ),
    );
    Ok(())
}
