//! Triangulation as a stage: wakes on each stereo frame, reads it in place, and publishes
//! the racket face centre and the shuttle in 3D. One definition for the process
//! (`main.rs`) and the in-process runner.

use crate::{Args, Clock, DEFAULT_SCHEDULE, PartCosts, Triangulator, TriangulatorParams};
use hdrhistogram::Histogram;
use myoflow_runtime::{
    Ctx, Flow, Keep, Ports, Schedule, Sendable, SliceReader, SliceView, StageArgs, StageDef, Task,
    TaskError, Trigger, Writer, is_lockstep, monotonic_ns,
};
use myoflow_schema::{FrameHeader, Service, Targets};
use serde::Serialize;
use std::collections::BTreeMap;

/// Longest part cost the histograms hold, ns (longer ones are clamped to it).
const MAX_COST_NS: u64 = 10_000_000_000;

/// The triangulation stage (`myoflow-triangulation`).
pub struct TriangulationStage;

/// The triangulator with its ports and its cost histograms.
pub struct TriangulationTask<P: Ports> {
    tri: Triangulator,
    frames: P::SliceSub<u8, FrameHeader>,
    targets: P::Pub<Targets>,
    /// Real time only: lockstep runs stay free of wall-clock reads (their costs read 0).
    timed: bool,
    threads: usize,
    parts: [Histogram<u64>; 4],
    step_ns: Histogram<u64>,
    seq: u64,
    racket_seen: u64,
    shuttle_seen: u64,
    failures: u64,
}

/// Per marker and shuttle.
#[derive(Debug, Serialize)]
pub struct PerTarget<T> {
    pub marker: T,
    pub shuttle: T,
}

/// Triangulation's part of its summary line.
#[derive(Debug, Serialize)]
pub struct TriangulationSummary {
    /// Frames processed.
    pub frames: u64,
    /// Frames in which the racket (marker) / the shuttle was found.
    pub racket_seen: u64,
    pub shuttle_seen: u64,
    /// Frames whose processing failed.
    pub failed: u64,
    /// Times a lost marker / shuttle was found again.
    pub reacquisitions: PerTarget<u64>,
    /// The downscale factor of the last whole-frame search (1: full resolution).
    pub full_frame_scale: PerTarget<i32>,
    /// OpenCV's thread count.
    pub opencv_threads: usize,
    /// A step's processing time (real time), p50, p99, max, ns.
    pub step_ns_p50_p99_max: [u64; 3],
    /// Per part of a step (see [`PartCosts`]), p50, p99, max, ns.
    pub parts_ns_p50_p99_max: BTreeMap<&'static str, [u64; 3]>,
}

fn p50_p99_max(h: &Histogram<u64>) -> [u64; 3] {
    if h.is_empty() {
        return [0; 3];
    }
    [h.value_at_quantile(0.5), h.value_at_quantile(0.99), h.max()]
}

impl StageDef for TriangulationStage {
    type Args = Args;
    type Prepared = Triangulator;
    type Task<P: Ports> = TriangulationTask<P>;
    const NAME: &'static str = "triangulation";
    const SCHEDULE: Schedule = DEFAULT_SCHEDULE;

    fn stage_args(args: &Args) -> &StageArgs {
        &args.stage
    }

    fn prepare(args: &Args) -> Result<Triangulator, TaskError> {
        Ok(Triangulator::from_files(
            &args.calibration,
            &args.robot,
            TriangulatorParams::default(),
        )?)
    }

    fn build<P: Ports>(
        mut tri: Triangulator,
        ports: &mut P,
    ) -> Result<TriangulationTask<P>, TaskError> {
        let timed = !is_lockstep(ports.config());
        if timed {
            tri.set_clock(Clock::new(monotonic_ns));
        }
        // OpenCV's own thread pool sized to the CPUs this process may run on, read after the
        // stage pinned it: pinned to one (the real-time pipelines pin vision to CPU 0),
        // worker threads would only queue behind each other on that CPU.
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        opencv::core::set_num_threads(i32::try_from(threads).unwrap_or(1))
            .map_err(|e| format!("setting OpenCV's thread count: {e}"))?;
        // Allocated now: recording within the bounds never allocates.
        let histogram = || Histogram::<u64>::new_with_bounds(1, MAX_COST_NS, 3);
        Ok(TriangulationTask {
            tri,
            // Only the newest frame matters: vision that falls behind skips, never queues.
            frames: ports.slice_subscriber(Service::StereoFrame, Keep::Latest, Trigger::Wake)?,
            targets: ports.publisher(Service::Targets)?,
            timed,
            threads,
            parts: [histogram()?, histogram()?, histogram()?, histogram()?],
            step_ns: histogram()?,
            seq: 0,
            racket_seen: 0,
            shuttle_seen: 0,
            failures: 0,
        })
    }
}

impl<P: Ports> Task for TriangulationTask<P> {
    type Summary = TriangulationSummary;

    fn step(&mut self, ctx: &mut Ctx<'_>) -> Result<Flow, TaskError> {
        let Some(frame) = self.frames.take_latest()? else {
            return Ok(Flow::Continue);
        };
        let mut out = self.targets.loan()?;
        let t0 = if self.timed { monotonic_ns() } else { 0 };
        if let Err(e) = self
            .tri
            .step_payload(frame.header(), frame.payload(), &mut out)
        {
            self.failures += 1;
            if self.failures == 1 || self.failures % 30 == 0 {
                eprintln!("triangulation: {e} ({} frames failed)", self.failures);
            }
        } else if self.timed {
            self.step_ns
                .saturating_record(monotonic_ns().saturating_sub(t0).max(1));
            let costs = self.tri.last_report().costs.as_array();
            for (h, c) in self.parts.iter_mut().zip(costs) {
                h.saturating_record(c.max(1));
            }
        }
        self.racket_seen += u64::from(out.racket.valid != 0);
        self.shuttle_seen += u64::from(out.shuttle.valid != 0);
        self.seq += 1;
        // Lockstep: stamped with the tick it ran at; real time: the frame's own tick.
        out.header.tick = ctx.lockstep_tick().unwrap_or(frame.header().header.tick);
        out.header.seq = self.seq;
        out.header.publish_ns = ctx.now_ns();
        out.send()?;
        Ok(Flow::Continue)
    }

    fn summary(&self) -> TriangulationSummary {
        let counts = self.tri.counts();
        let [marker_scale, cork_scale] = self.tri.full_frame_scales();
        TriangulationSummary {
            frames: self.seq,
            racket_seen: self.racket_seen,
            shuttle_seen: self.shuttle_seen,
            failed: self.failures,
            reacquisitions: PerTarget {
                marker: counts.marker_reacquisitions,
                shuttle: counts.shuttle_reacquisitions,
            },
            full_frame_scale: PerTarget {
                marker: marker_scale,
                shuttle: cork_scale,
            },
            opencv_threads: self.threads,
            step_ns_p50_p99_max: p50_p99_max(&self.step_ns),
            parts_ns_p50_p99_max: PartCosts::NAMES
                .iter()
                .zip(&self.parts)
                .map(|(name, h)| (*name, p50_p99_max(h)))
                .collect(),
        }
    }
}
