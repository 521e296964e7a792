//! `myoflow run`: start every stage of a pipeline as its own process, watch them, stop
//! them in order, and summarise.

use crate::InputError;
use crate::pipeline::{Pipeline, StageSpec};
use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use myoflow_runtime::{Keep, Schedule, Stage, StageConfig, cleanup_dead_nodes, leftover_files};
use myoflow_schema::{
    CorrectionsHeader, FrameHeader, Header, Heartbeat, MotionEvent, MotionEventKind, MotorCommand,
    MuscleRef, MuscleState, SensorReading, Service, Targets, WorldState,
};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Prefix of the one line each stage prints on stdout when it stops.
use myoflow_runtime::SUMMARY_PREFIX;

#[derive(Args)]
pub struct RunArgs {
    /// The pipeline file.
    pipeline: PathBuf,
    /// Stop after this many seconds (default: when the last trial has ended).
    #[arg(long)]
    duration: Option<f64>,
    /// Trials to play (replaces {trials} in stage arguments).
    #[arg(long)]
    trials: Option<u32>,
    /// Seed (replaces {seed} in stage arguments).
    #[arg(long)]
    seed: Option<u64>,
    /// Run under another namespace than the file's (parallel pipelines, tests).
    #[arg(long)]
    namespace: Option<String>,
    /// Print the summary as one JSON object.
    #[arg(long)]
    json: bool,
}

/// First and last (sequence, publish time) seen on one service: its rate without counting
/// every sample (the supervisor only peeks at the newest one).
#[derive(Default, Clone, Copy)]
struct Flow {
    first: Option<(u64, u64)>,
    last: Option<(u64, u64)>,
}

impl Flow {
    fn see(&mut self, h: &Header) {
        if h.seq == 0 {
            return;
        }
        let v = (h.seq, h.publish_ns);
        self.first.get_or_insert(v);
        self.last = Some(v);
    }

    fn report(&self) -> Value {
        match (self.first, self.last) {
            (Some((s0, t0)), Some((s1, t1))) if t1 > t0 => json!({
                "messages": s1 - s0 + 1,
                "rate_hz": (s1 - s0) as f64 / ((t1 - t0) as f64 * 1e-9),
            }),
            (Some(_), Some(_)) => json!({"messages": 1, "rate_hz": null}),
            _ => json!({"messages": 0, "rate_hz": null}),
        }
    }
}

/// Peeks at the newest sample of every data service.
struct Monitor {
    muscle_ref: myoflow_runtime::Subscriber<MuscleRef>,
    muscle_state: myoflow_runtime::Subscriber<MuscleState>,
    motor_command: myoflow_runtime::Subscriber<MotorCommand>,
    sensor_reading: myoflow_runtime::Subscriber<SensorReading>,
    world_state: myoflow_runtime::Subscriber<WorldState>,
    targets: myoflow_runtime::Subscriber<Targets>,
    frames: myoflow_runtime::SliceSubscriber<u8, FrameHeader>,
    corrections: myoflow_runtime::SliceSubscriber<f64, CorrectionsHeader>,
    flows: BTreeMap<&'static str, Flow>,
}

impl Monitor {
    fn new(me: &Stage) -> Result<Self> {
        Ok(Self {
            muscle_ref: me.subscriber(Service::MuscleRef, Keep::Latest)?,
            muscle_state: me.subscriber(Service::MuscleState, Keep::Latest)?,
            motor_command: me.subscriber(Service::MotorCommand, Keep::Latest)?,
            sensor_reading: me.subscriber(Service::SensorReading, Keep::Latest)?,
            world_state: me.subscriber(Service::WorldState, Keep::Latest)?,
            targets: me.subscriber(Service::Targets, Keep::Latest)?,
            frames: me.slice_subscriber(Service::StereoFrame, Keep::Latest)?,
            corrections: me.slice_subscriber(Service::Corrections, Keep::Latest)?,
            flows: [
                "muscle_ref",
                "muscle_state",
                "motor_command",
                "sensor_reading",
                "world_state",
                "targets",
                "stereo_frame",
                "corrections",
            ]
            .into_iter()
            .map(|n| (n, Flow::default()))
            .collect(),
        })
    }

    fn poll(&mut self) -> Result<()> {
        for (name, h) in [
            (
                "muscle_ref",
                self.muscle_ref.take_latest()?.map(|x| x.header),
            ),
            (
                "muscle_state",
                self.muscle_state.take_latest()?.map(|x| x.header),
            ),
            (
                "motor_command",
                self.motor_command.take_latest()?.map(|x| x.header),
            ),
            (
                "sensor_reading",
                self.sensor_reading.take_latest()?.map(|x| x.header),
            ),
            (
                "world_state",
                self.world_state.take_latest()?.map(|x| x.header),
            ),
            ("targets", self.targets.take_latest()?.map(|x| x.header)),
            (
                "stereo_frame",
                self.frames.take_latest()?.map(|x| x.header().header),
            ),
            (
                "corrections",
                self.corrections.take_latest()?.map(|x| x.header().header),
            ),
        ] {
            if let Some(h) = h {
                self.flows.entry(name).or_default().see(&h);
            }
        }
        Ok(())
    }

    fn report(&self) -> Value {
        Value::Object(
            self.flows
                .iter()
                .map(|(k, f)| (k.to_string(), f.report()))
                .collect(),
        )
    }
}

struct Running {
    spec: StageSpec,
    child: Child,
    pid: u32,
    summary: Arc<Mutex<Option<Value>>>,
    exit: Option<std::process::ExitStatus>,
}

pub fn run(args: RunArgs) -> Result<()> {
    let pipeline = Pipeline::load(&args.pipeline).map_err(|e| InputError(anyhow!(e)))?;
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
    let binaries: Vec<PathBuf> = pipeline
        .stages
        .iter()
        .map(|s| pipeline.resolve_binary(s))
        .collect();
    for (s, b) in pipeline.stages.iter().zip(&binaries) {
        if b.components().count() > 1 && !b.is_file() {
            return Err(InputError(anyhow!(
                "{}: stage '{}': binary {} does not exist (build it: cargo build --release)",
                pipeline.file.display(),
                s.name,
                b.display()
            ))
            .into());
        }
    }

    let stale = cleanup_dead_nodes(&ns).context("cleaning up dead nodes")?;
    if stale.removed > 0 {
        eprintln!(
            "run: removed the resources of {} dead node(s) of namespace '{ns}'",
            stale.removed
        );
    }

    // The supervisor's own port on the pipeline: heartbeats and motion events.
    let mut me = Stage::new(StageConfig::new(
        &ns,
        "supervisor",
        Schedule::Periodic {
            period: Duration::from_millis(10),
        },
    ))?;
    let heartbeats = me.subscriber::<Heartbeat>(Service::Heartbeat, Keep::All(256))?;
    let events = me.subscriber::<MotionEvent>(Service::MotionEvent, Keep::All(64))?;
    let mut monitor = Monitor::new(&me)?;

    let mut running = Vec::new();
    for (spec, bin) in pipeline.stages.iter().zip(&binaries) {
        match spawn(spec, bin, &ns, trials, seed) {
            Ok(r) => running.push(r),
            Err(e) => {
                stop_all(&mut running);
                return Err(e);
            }
        }
    }

    let started = Instant::now();
    let mut last: BTreeMap<String, Heartbeat> = BTreeMap::new();
    let mut ended_trials = 0u32;
    let mut failure = None;
    let mut all_ended_at = None;
    while let Some(_wake) = me.wait()? {
        monitor.poll()?;
        while let Some(hb) = heartbeats.take()? {
            last.insert(hb.stage_name().to_owned(), *hb);
        }
        while let Some(e) = events.take()? {
            if e.kind == MotionEventKind::ENDED {
                ended_trials = ended_trials.max(e.trial);
            }
        }
        if let Some(r) = running
            .iter_mut()
            .find_map(|r| match r.child.try_wait() {
                Ok(Some(status)) => Some((r, status)),
                _ => None,
            })
            .map(|(r, status)| {
                r.exit = Some(status);
                r
            })
        {
            let status = r.exit;
            failure = Some(format!(
                "stage '{}' (pid {}) exited early: {}",
                r.spec.name,
                r.pid,
                status.map_or("unknown status".into(), |s| s.to_string())
            ));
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
    let wall_s = started.elapsed().as_secs_f64();
    stop_all(&mut running);
    while let Some(hb) = heartbeats.take()? {
        last.insert(hb.stage_name().to_owned(), *hb);
    }
    let services = monitor.report();
    drop(monitor);
    drop(heartbeats);
    drop(events);
    drop(me);
    let leftovers = leftover_files(&ns).unwrap_or_default();

    let stages: Vec<Value> = running
        .iter()
        .map(|r| {
            let summary = r.summary.lock().ok().and_then(|s| s.clone());
            let hb = last.get(&r.spec.name);
            let field = |k: &str| summary.as_ref().and_then(|s| s.get(k).cloned());
            let num = |k: &str, v: u64| field(k).and_then(|x| x.as_u64()).unwrap_or(v);
            let msgs_in = num("messages_in", hb.map_or(0, |h| h.messages_in));
            let msgs_out = num("messages_out", hb.map_or(0, |h| h.messages_out));
            let proc_ns = field("processing_ns")
                .unwrap_or_else(|| json!(hb.map_or([0; 3], |h| h.processing_ns)));
            json!({
                "name": r.spec.name,
                "pid": r.pid,
                "exit": r.exit.map(|s| s.to_string()),
                "messages_in": msgs_in,
                "messages_out": msgs_out,
                "deadline_misses": num("deadline_misses", hb.map_or(0, |h| h.deadline_misses)),
                "processing_ns_p50_p99_max": proc_ns,
                "extra": field("extra"),
            })
        })
        .collect();
    let outcomes = stages
        .iter()
        .find_map(|s| s["extra"].get("trials").cloned())
        .unwrap_or(Value::Null);
    let report = json!({
        "pipeline": pipeline.section.name,
        "namespace": ns,
        "clock": format!("{:?}", pipeline.section.clock).to_lowercase(),
        "wall_s": wall_s,
        "trials_ended": ended_trials,
        "stages": stages,
        "services": services,
        "trials": outcomes,
        "leftover_shm_files": leftovers.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        "failure": failure,
    });
    if args.json {
        println!("{report}");
    } else {
        print_table(&report);
    }
    if let Some(f) = failure {
        bail!("{f}");
    }
    if !leftovers.is_empty() {
        bail!(
            "{} iceoryx2 file(s) of namespace '{ns}' were left behind",
            leftovers.len()
        );
    }
    Ok(())
}

fn spawn(spec: &StageSpec, bin: &PathBuf, ns: &str, trials: u32, seed: u64) -> Result<Running> {
    let mut cmd = Command::new(bin);
    for a in &spec.args {
        cmd.arg(
            a.replace("{trials}", &trials.to_string())
                .replace("{seed}", &seed.to_string()),
        );
    }
    cmd.args(["--namespace", ns, "--stage-name", &spec.name]);
    if let Some(c) = spec.cpu {
        cmd.args(["--cpu", &c.to_string()]);
    }
    if let Some(p) = spec.priority {
        cmd.args(["--priority", &p.to_string()]);
    }
    cmd.stdout(Stdio::piped()).stdin(Stdio::null());
    let mut child = cmd.spawn().map_err(|e| {
        InputError(anyhow!(
            "stage '{}': cannot start {}: {e}",
            spec.name,
            bin.display()
        ))
    })?;
    let pid = child.id();
    let summary = Arc::new(Mutex::new(None));
    if let Some(out) = child.stdout.take() {
        let (name, slot) = (spec.name.clone(), Arc::clone(&summary));
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                if let Some(js) = line.strip_prefix(SUMMARY_PREFIX) {
                    if let (Ok(v), Ok(mut s)) = (serde_json::from_str::<Value>(js), slot.lock()) {
                        *s = Some(v);
                    }
                } else {
                    eprintln!("[{name}] {line}");
                }
            }
        });
    }
    Ok(Running {
        spec: spec.clone(),
        child,
        pid,
        summary,
        exit: None,
    })
}

/// SIGTERM in stop order (the motor driver last, after it has commanded offset tension),
/// reaping each child; SIGKILL for one that does not stop within 3 s.
fn stop_all(running: &mut [Running]) {
    let mut order: Vec<usize> = (0..running.len()).collect();
    order.sort_by_key(|&i| running[i].spec.stop_order);
    for i in order {
        let r = &mut running[i];
        if r.exit.is_some() {
            continue;
        }
        // SAFETY: kill(2) on our own child's pid, which is not reaped yet (so not reused).
        unsafe { libc::kill(r.pid as libc::pid_t, libc::SIGTERM) };
        let deadline = Instant::now() + Duration::from_secs(3);
        loop {
            match r.child.try_wait() {
                Ok(Some(s)) => {
                    r.exit = Some(s);
                    break;
                }
                Ok(None) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(5))
                }
                _ => {
                    let _ = r.child.kill();
                    r.exit = r.child.wait().ok();
                    eprintln!(
                        "run: stage '{}' did not stop on SIGTERM; killed",
                        r.spec.name
                    );
                    break;
                }
            }
        }
    }
    // Give the summary readers a moment to see the closing lines.
    std::thread::sleep(Duration::from_millis(50));
}

fn print_table(report: &Value) {
    println!(
        "pipeline '{}' (namespace '{}'): {:.2} s, {} trial(s) ended",
        report["pipeline"].as_str().unwrap_or(""),
        report["namespace"].as_str().unwrap_or(""),
        report["wall_s"].as_f64().unwrap_or(0.0),
        report["trials_ended"]
    );
    println!(
        "{:16} {:>8} {:>10} {:>10} {:>10} {:>10} {:>8}",
        "stage", "pid", "in", "out", "p50 us", "p99 us", "missed"
    );
    for s in report["stages"].as_array().into_iter().flatten() {
        let p = |i: usize| s["processing_ns_p50_p99_max"][i].as_f64().unwrap_or(0.0) / 1000.0;
        println!(
            "{:16} {:>8} {:>10} {:>10} {:>10.1} {:>10.1} {:>8}",
            s["name"].as_str().unwrap_or(""),
            s["pid"],
            s["messages_in"],
            s["messages_out"],
            p(0),
            p(1),
            s["deadline_misses"]
        );
    }
    println!("{:16} {:>10} {:>10}", "service", "messages", "rate Hz");
    for (name, f) in report["services"].as_object().into_iter().flatten() {
        println!(
            "{:16} {:>10} {:>10.1}",
            name,
            f["messages"],
            f["rate_hz"].as_f64().unwrap_or(f64::NAN)
        );
    }
    for t in report["trials"].as_array().into_iter().flatten() {
        println!(
            "  trial {}: {}",
            t["trial"],
            if t["hit"].as_bool() == Some(true) {
                "HIT".to_owned()
            } else {
                format!("miss by {} m", t["miss_distance_m"])
            }
        );
    }
}
