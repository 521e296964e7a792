//! The supervisor of a real-time pipeline: starts every stage as its own process, notices a
//! stage that died or hung, cleans its iceoryx2 resources, restarts it within its policy,
//! stops everything in order and reports.
//!
//! ```text
//! let plan = Plan::new(&pipeline, &binaries, &ns, trials, seed);   // or run_cmd::prepare()
//! preflight::check(&pipeline, &plan)?;         // nothing started yet
//! let _claim = claim::claim(&plan.namespace)?; // one supervisor per namespace, held
//! stale::clear_namespace(&plan)?;              // orphans of a killed supervisor
//! let me = Stage::new(..."supervisor"...)?;    // the supervisor's node
//! let mut sup = Supervisor::new(&me, plan)?;
//! sup.spawn_all()?;
//! while let Some(_) = me.wait()? {             // None on SIGINT/SIGTERM
//!     if let Status::Failed(why) = sup.poll()? { ... break }
//! }
//! sup.stop_all();                              // stop_order, reaped, dead nodes cleaned
//! let stages = sup.report();                   // per-stage JSON
//! ```

pub mod child;
pub mod claim;
pub mod monitor;
mod plan;
pub mod policy;
pub mod report;
pub mod stale;

use anyhow::{Context, Result};
use child::{StageProcess, describe};
use myoflow_runtime::{Keep, Stage, Subscriber, cleanup_dead_nodes};
use myoflow_schema::{Heartbeat, Service};
pub use plan::{Plan, StagePlan};
use policy::Decision;
use serde_json::{Value, json};
use std::time::{Duration, Instant};

/// How long a stage has to stop on SIGTERM before it is SIGKILLed.
pub const STOP_GRACE: Duration = Duration::from_secs(3);

/// One end of a stage process.
#[derive(Debug, Clone)]
pub struct ExitRecord {
    pub pid: u32,
    /// As std prints it: `exit status: 1`, `signal: 9 (SIGKILL)`.
    pub status: String,
    /// The supervisor killed it because it sent no heartbeat.
    pub hung: bool,
    /// Seconds since [`Supervisor::spawn_all`].
    pub at_s: f64,
}

struct Slot {
    plan: StagePlan,
    process: Option<StageProcess>,
    restarts: u32,
    /// Ends noticed while the pipeline ran (not the final stop).
    exits: Vec<ExitRecord>,
    /// Restart number and when to start it.
    pending: Option<(u32, Instant)>,
    last_heartbeat: Option<Heartbeat>,
    last_heartbeat_at: Option<Instant>,
}

/// State of the pipeline after a [`Supervisor::poll`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Status {
    /// Every stage runs or waits for its restart.
    Running,
    /// A stage ended beyond its policy (or in lockstep): stop everything.
    Failed(String),
}

/// The supervisor of one pipeline run (see the module doc for the call order).
pub struct Supervisor {
    namespace: String,
    lockstep: bool,
    heartbeat_timeout: Duration,
    slots: Vec<Slot>,
    heartbeats: Subscriber<Heartbeat>,
    started: Instant,
    stopped: bool,
}

impl Supervisor {
    /// Subscribes to the stages' heartbeats through the supervisor's own node `me`; starts
    /// nothing yet.
    pub fn new(me: &Stage, plan: Plan) -> Result<Supervisor> {
        let heartbeats = me
            .subscriber::<Heartbeat>(Service::Heartbeat, Keep::All(256))
            .context("subscribing to the heartbeats")?;
        Ok(Supervisor {
            namespace: plan.namespace,
            lockstep: plan.lockstep,
            heartbeat_timeout: plan.heartbeat_timeout,
            slots: plan
                .stages
                .into_iter()
                .map(|plan| Slot {
                    plan,
                    process: None,
                    restarts: 0,
                    exits: Vec::new(),
                    pending: None,
                    last_heartbeat: None,
                    last_heartbeat_at: None,
                })
                .collect(),
            heartbeats,
            started: Instant::now(),
            stopped: false,
        })
    }

    /// Starts every stage in file order. On an error the ones already started are stopped.
    pub fn spawn_all(&mut self) -> Result<()> {
        self.started = Instant::now();
        for i in 0..self.slots.len() {
            if let Err(e) = self.spawn(i) {
                self.stop_all();
                return Err(e);
            }
        }
        Ok(())
    }

    fn spawn(&mut self, i: usize) -> Result<()> {
        let slot = &mut self.slots[i];
        let p = &slot.plan;
        let process = StageProcess::spawn(&p.spec.name, &p.binary, &p.args_for(slot.restarts))
            .with_context(|| {
                format!(
                    "stage '{}': cannot start {}",
                    p.spec.name,
                    p.binary.display()
                )
            })?;
        slot.process = Some(process);
        slot.last_heartbeat_at = None;
        Ok(())
    }

    /// Reads the heartbeats, reaps ended stages, kills hung ones, cleans the dead nodes'
    /// resources and restarts within policy. Call it at least every 100 ms (the run loop
    /// does every 10 ms) so a dead stage is noticed in time.
    pub fn poll(&mut self) -> Result<Status> {
        let now = Instant::now();
        while let Some(hb) = self.heartbeats.take()? {
            if let Some(slot) = self.slots.iter_mut().find(|s| {
                s.plan.spec.name == hb.stage_name()
                    && s.process.as_ref().is_some_and(|p| p.pid == hb.pid)
            }) {
                slot.last_heartbeat = Some(*hb);
                slot.last_heartbeat_at = Some(now);
            }
        }
        let mut failure = None;
        for i in 0..self.slots.len() {
            if let Some(why) = self.check_slot(i, now)? {
                failure.get_or_insert(why);
            }
        }
        Ok(failure.map_or(Status::Running, Status::Failed))
    }

    /// One stage's turn in [`Supervisor::poll`]: `Some(message)` fails the run.
    fn check_slot(&mut self, i: usize, now: Instant) -> Result<Option<String>> {
        let timeout = self.heartbeat_timeout;
        let at_s = now.duration_since(self.started).as_secs_f64();
        let slot = &mut self.slots[i];
        if let Some(proc) = slot.process.as_mut().filter(|p| p.exit.is_none()) {
            let (status, hung) = match proc.try_reap() {
                Some(s) => (s, false),
                None => match policy::hung(now, proc.started, slot.last_heartbeat_at, timeout) {
                    None => return Ok(None),
                    Some(silence) => {
                        eprintln!(
                            "run: stage '{}' (pid {}) sent no heartbeat for {} ms: hung, killing it",
                            slot.plan.spec.name,
                            proc.pid,
                            silence.as_millis()
                        );
                        match proc.kill() {
                            Some(s) => (s, true),
                            None => return Ok(None),
                        }
                    }
                },
            };
            let pid = proc.pid;
            slot.exits.push(ExitRecord {
                pid,
                status: describe(Some(status)),
                hung,
                at_s,
            });
            let how = if hung {
                format!("(pid {pid}) hung and was killed")
            } else {
                format!("(pid {pid}) ended ({status})")
            };
            let report = cleanup_dead_nodes(&self.namespace)
                .with_context(|| format!("cleaning up after stage '{}'", slot.plan.spec.name))?;
            let cleaned = if report.removed > 0 {
                format!(", removed {} dead node(s)", report.removed)
            } else {
                String::new()
            };
            match policy::decide(
                &slot.plan.spec,
                slot.plan.policy,
                self.lockstep,
                slot.restarts,
                status.success() && !hung,
                &how,
            ) {
                Decision::Fail(why) => return Ok(Some(why)),
                Decision::Restart { n, after } => {
                    eprintln!(
                        "run: stage '{}' {how}{cleaned}; restart {n}/{} in {} ms",
                        slot.plan.spec.name,
                        slot.plan.spec.max_restarts,
                        after.as_millis()
                    );
                    slot.pending = Some((n, now + after));
                }
            }
        }
        let slot = &mut self.slots[i];
        if let Some((n, at)) = slot.pending
            && now >= at
        {
            slot.pending = None;
            slot.restarts = n;
            // A node that died since the end was noticed (or a crash of iceoryx2 cleanup
            // racing another cleaner) must not be in the way of the new process.
            let _ = cleanup_dead_nodes(&self.namespace);
            if let Err(e) = self.spawn(i) {
                return Ok(Some(crate::error_text::one_line(&e)));
            }
            let slot = &self.slots[i];
            eprintln!(
                "run: stage '{}' restarted (restart {n}, pid {})",
                slot.plan.spec.name,
                slot.process.as_ref().map_or(0, |p| p.pid)
            );
        }
        Ok(None)
    }

    /// SIGTERM to every stage in stop order (the motor driver last, so it commands offset
    /// tension after everything upstream stopped), each reaped before the next; SIGKILL for
    /// one that does not stop within [`STOP_GRACE`]. Then removes what killed stages left.
    /// Idempotent; also runs on drop.
    pub fn stop_all(&mut self) {
        if self.stopped {
            return;
        }
        self.stopped = true;
        let mut order: Vec<usize> = (0..self.slots.len()).collect();
        order.sort_by_key(|&i| (self.slots[i].plan.spec.stop_order, i));
        for i in order {
            let slot = &mut self.slots[i];
            slot.pending = None;
            if let Some(p) = slot.process.as_mut()
                && p.stop(STOP_GRACE)
            {
                eprintln!(
                    "run: stage '{}' (pid {}) did not stop on SIGTERM; killed",
                    slot.plan.spec.name, p.pid
                );
            }
        }
        // Give the summary readers a moment to see the closing lines.
        std::thread::sleep(Duration::from_millis(50));
        let _ = self.drain_heartbeats();
        let _ = cleanup_dead_nodes(&self.namespace);
    }

    fn drain_heartbeats(&mut self) -> Result<()> {
        while let Some(hb) = self.heartbeats.take()? {
            if let Some(slot) = self.slots.iter_mut().find(|s| {
                s.plan.spec.name == hb.stage_name()
                    && s.process.as_ref().is_some_and(|p| p.pid == hb.pid)
            }) {
                slot.last_heartbeat = Some(*hb);
            }
        }
        Ok(())
    }

    /// Process ids of the running stages, file order (0 for one waiting for its restart).
    pub fn pids(&self) -> Vec<(String, u32)> {
        self.slots
            .iter()
            .map(|s| {
                let pid = s
                    .process
                    .as_ref()
                    .filter(|p| p.exit.is_none())
                    .map_or(0, |p| p.pid);
                (s.plan.spec.name.clone(), pid)
            })
            .collect()
    }

    /// The newest heartbeat of each stage's current process.
    #[allow(dead_code)] // for the lockstep driver
    pub fn last_heartbeat(&self, stage: &str) -> Option<&Heartbeat> {
        self.slots
            .iter()
            .find(|s| s.plan.spec.name == stage)
            .and_then(|s| s.last_heartbeat.as_ref())
    }

    /// Per stage, file order: name, pid, exit, restarts, exits (ends while running) and the
    /// counters from its closing summary (or its last heartbeat).
    pub fn report(&self) -> Vec<Value> {
        self.slots
            .iter()
            .map(|s| {
                let proc = s.process.as_ref();
                let summary = proc.and_then(|p| p.summary());
                let exits: Vec<Value> = s
                    .exits
                    .iter()
                    .map(|e| json!({"pid": e.pid, "status": e.status, "hung": e.hung, "at_s": e.at_s}))
                    .collect();
                let mut m = serde_json::Map::new();
                m.insert("name".into(), json!(s.plan.spec.name));
                m.insert("index".into(), json!(s.plan.index));
                m.insert("pid".into(), json!(proc.map_or(0, |p| p.pid)));
                m.insert(
                    "exit".into(),
                    json!(proc.and_then(|p| p.exit).map(|x| x.to_string())),
                );
                m.insert("restarts".into(), json!(s.restarts));
                m.insert("exits".into(), Value::Array(exits));
                m.extend(report::stage_counters(
                    summary.as_ref(),
                    s.last_heartbeat.as_ref(),
                ));
                Value::Object(m)
            })
            .collect()
    }
}

impl Drop for Supervisor {
    /// An early return or a panic must not leave stages running.
    fn drop(&mut self) {
        self.stop_all();
    }
}
