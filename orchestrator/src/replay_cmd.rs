//! `myoflow replay FILE.mcap --from STAGE`: feeds a lockstep recording into the stages from
//! STAGE on (in pipeline-file order) and checks that they publish what they published when
//! it was recorded, bit for bit.
//!
//! The stages before STAGE do not run: their recorded messages are delivered at the ticks
//! stamped in them. The stages from STAGE on run in this process with the in-process runner,
//! under the lockstep rules, so a stage sees exactly the inputs it saw in the recorded run
//! and, being deterministic, must publish the same bytes. A difference means the stage (or
//! its configuration, or the seed) is not the one recorded.

use crate::InputError;
use crate::inprocess::{self, StagePlan, WireMsg, task_error};
use crate::pipeline::{Pipeline, StageKind};
use crate::record::{self, FrameRecording};
use crate::supervise::Plan;
use anyhow::{Result, anyhow, bail};
use clap::Args;
use myoflow_schema::{MotorCommand, Service, WorldState};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::path::PathBuf;

#[derive(Args)]
pub struct ReplayArgs {
    /// A recording of a lockstep run (`myoflow run … --record FILE.mcap`).
    pub recording: PathBuf,
    /// The first stage to run again; it and the stages after it in the pipeline file run,
    /// the ones before are played from the recording.
    #[arg(long)]
    pub from: String,
    /// The pipeline that was recorded.
    #[arg(long, default_value = "config/pipelines/fake.toml")]
    pub pipeline: PathBuf,
    /// The recorded run's seed and trials (the pipeline file's by default).
    #[arg(long)]
    pub seed: Option<u64>,
    #[arg(long)]
    pub trials: Option<u32>,
    #[arg(long)]
    pub json: bool,
    /// Shift every position in the recorded ground truth (`world_state`) fed to the stages
    /// by this much along x, m: what the stages must not depend on (only the fake camera,
    /// which does not run from triangulation on, may read the truth).
    #[arg(long, default_value_t = 0.0)]
    pub perturb_truth_m: f64,
}

/// Moves every position of a ground-truth message by `dx` along x, m.
fn perturb(w: &mut WorldState, dx: f64) {
    for p in [&mut w.racket_face_m, &mut w.racket_grip_m, &mut w.shuttle_m]
        .into_iter()
        .chain(w.marker_corners_m.iter_mut())
    {
        p[0] += dx;
    }
    for q in w.joint_angles_rad.iter_mut() {
        *q += dx;
    }
}

/// Per service: how the replayed messages compare with the recorded ones.
#[derive(Default)]
struct Compare {
    recorded: Vec<Vec<u8>>,
    replayed: usize,
    equal: usize,
    first_difference: Option<(usize, u64)>,
}

pub fn run(args: ReplayArgs) -> Result<()> {
    let report = execute(&args)?;
    if args.json {
        println!("{report}");
    } else {
        for (service, c) in report["services"].as_object().into_iter().flatten() {
            println!(
                "{service:16} recorded {:>7}  replayed {:>7}  equal {:>7}{}",
                c["recorded"],
                c["replayed"],
                c["equal"],
                if c["identical"].as_bool() == Some(true) {
                    "  identical"
                } else {
                    "  DIFFERENT"
                }
            );
        }
    }
    if report["identical"].as_bool() != Some(true) {
        bail!(
            "the replayed stages did not reproduce the recording {}",
            args.recording.display()
        );
    }
    Ok(())
}

/// Replays and compares; the report says per service what matched.
pub fn execute(args: &ReplayArgs) -> Result<Value> {
    let input = |e: anyhow::Error| anyhow::Error::from(InputError(e));
    let pipeline = Pipeline::load(&args.pipeline).map_err(|e| input(anyhow!(e)))?;
    let from = pipeline
        .stages
        .iter()
        .position(|s| s.name == args.from)
        .ok_or_else(|| {
            input(anyhow!(
                "--from {}: {} has no such stage (stages: {})",
                args.from,
                args.pipeline.display(),
                pipeline
                    .stages
                    .iter()
                    .map(|s| s.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
        })?;
    let recording = record::read(&args.recording).map_err(|e| input(anyhow!(e)))?;
    let binaries: Vec<PathBuf> = pipeline
        .stages
        .iter()
        .map(|s| pipeline.resolve_binary(s))
        .collect();
    let plan = Plan::new(
        &pipeline,
        &binaries,
        &pipeline.section.namespace,
        args.trials.unwrap_or(pipeline.section.trials),
        args.seed.unwrap_or(pipeline.section.seed),
    );
    let stages = StagePlan::all_of(&plan);
    let mut runner = inprocess::runner(&stages, |i| i >= from)?;
    let replayed: Vec<Service> = (from..stages.len())
        .flat_map(|i| runner.outputs(i).to_vec())
        .collect();

    let needs_frames = stages[from..]
        .iter()
        .any(|s| StageKind::of_binary(&s.binary) == Some(StageKind::Triangulation));
    if needs_frames
        && !replayed.contains(&Service::StereoFrame)
        && recording.frames == FrameRecording::Off
    {
        bail!(input(anyhow!(
            "{}: recorded without stereo frames, which --from {} needs (record with --record-frames raw or png)",
            args.recording.display(),
            args.from
        )));
    }
    // The recorded messages: compared (outputs of the stages that run) or fed (the others).
    let mut feed: BTreeMap<u64, Vec<WireMsg>> = BTreeMap::new();
    let mut compare: BTreeMap<Service, Compare> = BTreeMap::new();
    let mut last_tick = 0;
    let mut after_stop = 0usize;
    for m in &recording.messages {
        // The runtime's own services (heartbeats, the lockstep gate) are not the stages'.
        if matches!(
            m.service,
            Service::Heartbeat | Service::LockstepTick | Service::LockstepDone
        ) {
            continue;
        }
        let mut msg = WireMsg::recorded(m.service, &m.bytes);
        if args.perturb_truth_m != 0.0
            && m.service == Service::WorldState
            && let Some(moved) = msg.map(|w: &mut WorldState| perturb(w, args.perturb_truth_m))
        {
            msg = moved;
        }
        last_tick = last_tick.max(msg.tick());
        if replayed.contains(&m.service) {
            compare
                .entry(m.service)
                .or_default()
                .recorded
                .push(m.bytes.clone());
        } else {
            feed.entry(msg.tick()).or_default().push(msg);
        }
    }
    if last_tick == 0 {
        bail!(input(anyhow!(
            "{}: no lockstep messages (ticks) in the recording",
            args.recording.display()
        )));
    }
    // The motor driver's safe-stop command comes after the last tick, outside lockstep.
    let last_command = recording
        .of(Service::MotorCommand)
        .last()
        .and_then(|m| m.decode::<MotorCommand>());
    if let Some(c) = compare.get_mut(&Service::MotorCommand)
        && last_command.is_some_and(|m| m.safe_state != 0)
        && c.recorded.len() > 1
    {
        c.recorded.pop();
        after_stop += 1;
    }

    let empty = Vec::new();
    for tick in 1..=last_tick {
        runner
            .tick(feed.get(&tick).unwrap_or(&empty), |_, msg| {
                let c = compare.entry(msg.service).or_default();
                let i = c.replayed;
                c.replayed += 1;
                if c.recorded
                    .get(i)
                    .is_some_and(|r| r.as_slice() == msg.bytes())
                {
                    c.equal += 1;
                } else if c.first_difference.is_none() {
                    c.first_difference = Some((i, tick));
                }
            })
            .map_err(task_error)?;
    }
    let identical = compare
        .values()
        .all(|c| c.equal == c.recorded.len() && c.replayed == c.recorded.len());
    Ok(json!({
        "recording": args.recording,
        "from": args.from,
        "ran": stages[from..].iter().map(|s| s.name.clone()).collect::<Vec<_>>(),
        "fed_from_recording": stages[..from].iter().map(|s| s.name.clone()).collect::<Vec<_>>(),
        "ticks": last_tick,
        "identical": identical,
        "safe_stop_commands_skipped": after_stop,
        "services": compare.iter().map(|(s, c)| (s.suffix().to_owned(), json!({
            "recorded": c.recorded.len(),
            "replayed": c.replayed,
            "equal": c.equal,
            "identical": c.equal == c.recorded.len() && c.replayed == c.recorded.len(),
            "first_difference": c.first_difference.map(|(i, t)| json!({"index": i, "tick": t})),
        }))).collect::<serde_json::Map<_, _>>(),
    }))
}
