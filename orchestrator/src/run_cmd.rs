//! `myoflow run`: check the pipeline, start every stage as its own process under the
//! [`Supervisor`], stop them in order (at the end, on a failure, on SIGINT/SIGTERM) and
//! summarise.

use crate::InputError;
use crate::inprocess;
use crate::lockstep::{self, LockstepClock, StopRule, TICK_NS};
use crate::pipeline::{ClockMode, Pipeline};
use crate::preflight;
use crate::record::{FrameRecording, Recorder};
use crate::supervise::claim::{NamespaceClaim, claim};
use crate::supervise::monitor::Monitor;
use crate::supervise::report::print_table;
use crate::supervise::stale::{SUPERVISOR_STAGE, clear_namespace};
use crate::supervise::{Plan, Status, Supervisor};
use anyhow::{Result, anyhow, bail};
use clap::Args;
use myoflow_runtime::{
    Keep, Schedule, Stage, StageConfig, Subscriber, last_signal, leftover_files, list_nodes,
};
use myoflow_schema::{MotionEvent, MotionEventKind, Service};
use serde_json::{Value, json};
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Args)]
pub struct RunArgs {
    /// The pipeline file.
    pub pipeline: PathBuf,
    /// Stop after this many seconds (default: when the last trial has ended).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Trials to play (replaces {trials} in stage arguments).
    #[arg(long)]
    pub trials: Option<u32>,
    /// Seed (replaces {seed} in stage arguments).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run under another namespace than the file's (parallel pipelines, tests).
    #[arg(long)]
    pub namespace: Option<String>,
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Record every message of every service into this MCAP file.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// How stereo frames go into the recording.
    #[arg(long, value_enum, default_value = "off")]
    pub record_frames: FrameRecording,
    /// Run the stage libraries in this process, one thread, in file order (lockstep rules;
    /// the same log_hash as the multi-process lockstep run).
    #[arg(long)]
    pub in_process: bool,
    /// Refuse to start (exit 2) when a stage's CPU, SCHED_FIFO priority or memory lock
    /// cannot be applied, instead of warning and running without them (as the pipeline
    /// key `require_realtime = true`). For the robot.
    #[arg(long)]
    pub require_realtime: bool,
    /// Run on this clock instead of the file's: the same stages and arguments on the
    /// monotonic clock (realtime) or the supervisor's simulated ticks (lockstep).
    #[arg(long, value_enum)]
    pub clock: Option<ClockMode>,
}

/// A checked pipeline, ready to start: everything `run` needs after the input checks.
pub struct Prepared {
    pub pipeline: Pipeline,
    pub plan: Plan,
    pub trials: u32,
    pub seed: u64,
    /// The namespace, this process's until the run is over: keep it alive that long.
    pub claim: NamespaceClaim,
}

/// Loads and checks everything the user gave (input errors, exit code 2) and clears the
/// namespace of a killed earlier run; nothing of the pipeline is started yet.
pub fn prepare(args: &RunArgs) -> Result<Prepared> {
    let mut pipeline = Pipeline::load(&args.pipeline).map_err(|e| InputError(anyhow!(e)))?;
    pipeline.section.require_realtime |= args.require_realtime;
    if let Some(clock) = args.clock {
        pipeline.section.clock = clock;
    }
    let ns = args
        .namespace
        .clone()
        .unwrap_or_else(|| pipeline.section.namespace.clone());
    myoflow_schema::ServiceName::new(&ns).map_err(|e| InputError(anyhow!("--namespace: {e}")))?;
    let trials = args.trials.unwrap_or(pipeline.section.trials);
    let seed = args.seed.unwrap_or(pipeline.section.seed);
    if let Some(d) = args.duration
        && !(d.is_finite() && d > 0.0)
    {
        return Err(InputError(anyhow!(
            "--duration {d} must be a positive number of seconds"
        ))
        .into());
    }
    if trials == 0 && args.duration.is_none() {
        return Err(InputError(anyhow!(
            "0 trials means forever: give --duration (or --trials N)"
        ))
        .into());
    }
    let binaries: Vec<PathBuf> = pipeline
        .stages
        .iter()
        .map(|s| pipeline.resolve_binary(s))
        .collect();
    let plan = Plan::new(&pipeline, &binaries, &ns, trials, seed);
    preflight::check(&pipeline, &plan)?;
    let claim = claim(&ns)?;
    clear_namespace(&plan)?;
    Ok(Prepared {
        pipeline,
        plan,
        trials,
        seed,
        claim,
    })
}

/// Samples lost to queue overflow, from each stage's own count per input service
/// (`extra.runtime.dropped`): per stage (`dropped`, the total) and per service (summed over
/// the stages that read it), so that a loss shows where it happened. The same for what
/// newer samples superseded, by design, on sampled inputs (`superseded`), kept apart so
/// that it cannot hide a loss.
fn add_gap_counts(stages: &mut [Value], services: &mut Value) {
    for s in stages.iter_mut() {
        for key in ["dropped", "superseded"] {
            let per_service = s["extra"]["runtime"][key].as_object().cloned();
            let total: u64 = per_service
                .iter()
                .flatten()
                .filter_map(|(_, n)| n.as_u64())
                .sum();
            s[key] = json!(total);
            let Some(all) = services.as_object_mut() else {
                continue;
            };
            for (service, n) in per_service.into_iter().flatten() {
                let entry = all.entry(service).or_insert_with(|| json!({}));
                let before = entry[key].as_u64().unwrap_or(0);
                entry[key] = json!(before + n.as_u64().unwrap_or(0));
            }
        }
    }
}

pub fn run(args: RunArgs) -> Result<()> {
    let report = execute(&args)?;
    if args.json {
        println!("{report}");
    } else {
        print_table(&report);
    }
    if let Some(f) = report["failure"].as_str() {
        bail!("{f}");
    }
    if let Some(n) = report["leftover_error"].as_str() {
        bail!("{n}");
    }
    Ok(())
}

/// Runs a pipeline like `myoflow run` and returns its report (the object `--json` prints).
/// A failed run still returns its report, with `failure` set.
pub fn execute(args: &RunArgs) -> Result<Value> {
    if args.in_process {
        return in_process(args);
    }
    let Prepared {
        pipeline,
        plan,
        trials,
        seed,
        claim: _claim,
    } = prepare(args)?;
    let ns = plan.namespace.clone();
    let lockstep = plan.lockstep;
    let names: Vec<String> = plan.stages.iter().map(|s| s.spec.name.clone()).collect();

    // The supervisor's own node: heartbeats, motion events, rates; its wait() returns None
    // on SIGINT/SIGTERM, which then stops the stages in order like any other end.
    let mut me = Stage::new(StageConfig::new(
        &ns,
        SUPERVISOR_STAGE,
        Schedule::Periodic {
            period: Duration::from_millis(10),
        },
    ))?;
    let events = me.subscriber::<MotionEvent>(Service::MotionEvent, Keep::All(64))?;
    let mut monitor = Monitor::new(&me)?;
    let mut recorder = match &args.record {
        Some(path) => Some(Recorder::new(&me, path, args.record_frames)?),
        None => None,
    };
    // Lockstep: the clock's ports before any stage exists (ready reports are not replayed).
    let mut clock = if lockstep {
        Some(LockstepClock::new(&mut me, names)?)
    } else {
        None
    };
    let mut sup = Supervisor::new(&me, plan)?;
    sup.spawn_all()?;
    let pids: Vec<String> = sup
        .pids()
        .iter()
        .map(|(n, p)| format!("{n} pid {p}"))
        .collect();
    eprintln!("run: namespace '{ns}': started {}", pids.join(", "));

    let started = Instant::now();
    let mut ended_trials = 0u32;
    let mut failure = None;
    if let Some(clock) = clock.as_mut() {
        let stop = StopRule::new(args.duration, trials);
        let result = lockstep::drive(
            &mut me,
            clock,
            stop,
            || match sup.poll()? {
                Status::Failed(why) => bail!("{why}"),
                Status::Running => Ok(()),
            },
            |_tick| observe(&mut monitor, recorder.as_mut(), &events, &mut ended_trials),
        );
        if let Err(e) = result {
            let why = crate::error_text::one_line(&e);
            eprintln!("run: {why}; stopping the pipeline");
            failure = Some(why);
        }
    } else {
        let mut all_ended_at = None;
        while let Some(_wake) = me.wait()? {
            observe(&mut monitor, recorder.as_mut(), &events, &mut ended_trials)?;
            if let Status::Failed(why) = sup.poll()? {
                eprintln!("run: {why}; stopping the pipeline");
                failure = Some(why);
                break;
            }
            let elapsed = started.elapsed().as_secs_f64();
            match args.duration {
                Some(d) if elapsed >= d => break,
                None if ended_trials >= trials => {
                    // Let the last samples reach everyone before stopping.
                    let t = *all_ended_at.get_or_insert(elapsed);
                    if elapsed - t > 0.2 {
                        break;
                    }
                }
                _ => {}
            }
        }
    }
    let stopped_by = last_signal().map(signal_name);
    if let Some(s) = &stopped_by {
        eprintln!("run: {s}: stopping the pipeline in stop order");
    }
    let wall_s = started.elapsed().as_secs_f64();
    sup.stop_all();
    let mut stages = sup.report();
    let mut services = monitor.report();
    add_gap_counts(&mut stages, &mut services);
    let recording = match recorder.take() {
        Some(r) => {
            let s = r.finish()?;
            json!({"file": args.record, "messages": s.messages, "bytes": s.bytes,
                   "frames": s.frames, "lost": s.lost})
        }
        None => Value::Null,
    };
    let lockstep_report = clock.as_ref().map(|c| {
        for (s, (n, h)) in stages
            .iter_mut()
            .zip(c.published().iter().zip(c.stage_hashes()))
        {
            s["published"] = json!(n);
            s["log_hash"] = json!(lockstep::hex(*h));
        }
        (c.tick(), c.log_hash())
    });
    drop(clock);
    drop(sup);
    drop(monitor);
    drop(events);
    drop(me);
    let leftovers = leftover_files(&ns).unwrap_or_default();
    // A `myoflow status`, recorder or test probe still attached keeps its own files (and the
    // namespace's node counter) until it stops: not the pipeline's leftovers.
    let foreign: Vec<String> = list_nodes(&ns)
        .unwrap_or_default()
        .into_iter()
        .filter(|n| n.alive)
        .map(|n| format!("{} (pid {})", n.name, n.pid))
        .collect();
    if !foreign.is_empty() && !leftovers.is_empty() {
        eprintln!(
            "run: {} iceoryx2 file(s) remain while other nodes are attached to namespace '{ns}': {}",
            leftovers.len(),
            foreign.join(", ")
        );
    }
    let outcomes = stages
        .iter()
        .find_map(|s| s["extra"].get("trials").cloned())
        .unwrap_or(Value::Null);
    let (ticks, log_hash) = match lockstep_report {
        Some((t, h)) => (json!(t), json!(lockstep::hex(h))),
        None => (Value::Null, Value::Null),
    };
    let sim_s = ticks.as_u64().map(|t| t as f64 * TICK_NS as f64 * 1e-9);
    Ok(json!({
        "pipeline": pipeline.section.name,
        "namespace": ns,
        "clock": if lockstep { "lockstep" } else { "realtime" },
        "seed": seed,
        "wall_s": wall_s,
        "ticks": ticks,
        "sim_s": sim_s,
        "sim_per_wall": sim_s.map(|s| s / wall_s),
        "log_hash": log_hash,
        "trials_ended": ended_trials,
        "stages": stages,
        "services": services,
        "trials": outcomes,
        "recording": recording,
        "leftover_shm_files": leftovers.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        "leftover_error": (!leftovers.is_empty() && foreign.is_empty()).then(|| format!(
            "{} iceoryx2 file(s) of namespace '{ns}' were left behind",
            leftovers.len()
        )),
        "stopped_by": stopped_by,
        "failure": failure,
    }))
}

/// `--in-process`: the same checks, then every stage library in this thread (lockstep
/// rules, no iceoryx2, no processes), reporting the same `log_hash` as a lockstep run.
fn in_process(args: &RunArgs) -> Result<Value> {
    if args.clock == Some(ClockMode::Realtime) {
        return Err(InputError(anyhow!(
            "--in-process runs the lockstep rules in one thread; --clock realtime needs the \
             pipeline's processes"
        ))
        .into());
    }
    if args.record.is_some() {
        return Err(InputError(anyhow!(
            "--record needs the pipeline's processes; drop --in-process"
        ))
        .into());
    }
    let Prepared {
        pipeline,
        plan,
        trials,
        seed,
        claim: _claim,
    } = prepare(args)?;
    let r = inprocess::run(&plan, StopRule::new(args.duration, trials))?;
    let sim_s = r.ticks as f64 * TICK_NS as f64 * 1e-9;
    Ok(json!({
        "pipeline": pipeline.section.name,
        "namespace": plan.namespace,
        "clock": "lockstep",
        "in_process": true,
        "seed": seed,
        "wall_s": r.wall_s,
        "ticks": r.ticks,
        "sim_s": sim_s,
        "sim_per_wall": sim_s / r.wall_s,
        "log_hash": lockstep::hex(r.log_hash),
        "stages": r.stages.iter().map(|(name, n, h)| json!({
            "name": name, "published": n, "log_hash": lockstep::hex(*h)
        })).collect::<Vec<_>>(),
        "services": {},
        "trials": r.trials,
        "leftover_shm_files": [],
        "failure": Value::Null,
    }))
}

/// What the supervisor does with the pipeline's traffic between its checks: rates, the
/// recording, and the motion events (returned; the highest ended trial is kept).
fn observe(
    monitor: &mut Monitor,
    recorder: Option<&mut Recorder>,
    events: &Subscriber<MotionEvent>,
    ended_trials: &mut u32,
) -> Result<Vec<MotionEvent>> {
    monitor.poll()?;
    if let Some(r) = recorder {
        r.poll()?;
    }
    let mut seen = Vec::new();
    while let Some(e) = events.take()? {
        if e.kind == MotionEventKind::ENDED {
            *ended_trials = (*ended_trials).max(e.trial);
        }
        seen.push(*e);
    }
    Ok(seen)
}

fn signal_name(s: i32) -> String {
    match s {
        libc::SIGINT => "SIGINT".to_owned(),
        libc::SIGTERM => "SIGTERM".to_owned(),
        other => format!("signal {other}"),
    }
}
