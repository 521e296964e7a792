//! `myoflow run --in-process`: the same stage libraries in one process and one thread, in
//! the pipeline file's order, with the lockstep rules of the multi-process run (a stage at
//! tick k sees only what was published before tick k). Its `log_hash` equals the
//! multi-process lockstep run's: that equality is the test that the stage binaries are thin
//! shells over their libraries.

mod inbox;
mod stages;

use crate::lockstep::{StopRule, TICK_NS};
use anyhow::{Context, Result};
use myoflow_runtime::{LogHash, Schedule as RtSchedule};
use myoflow_schema::{
    CorrectionsHeader, FrameHeader, MotionEvent, MotorCommand, MuscleRef, MuscleState,
    SensorReading, Service, Targets, WorldState,
};
use serde_json::Value;
use std::time::Instant;

pub use inbox::Slice;

/// A message on the in-process bus.
#[derive(Debug, Clone)]
pub enum Msg {
    MuscleRef(MuscleRef),
    MotorCommand(MotorCommand),
    SensorReading(SensorReading),
    MuscleState(MuscleState),
    WorldState(WorldState),
    Targets(Targets),
    MotionEvent(MotionEvent),
    Frame(Slice<u8, FrameHeader>),
    Corrections(Slice<f64, CorrectionsHeader>),
}

impl Msg {
    /// Folds the message into a stage's log hash exactly as the runtime's publishers do.
    fn mix_into(&self, h: &mut LogHash) {
        match self {
            Msg::MuscleRef(m) => h.mix_message(Service::MuscleRef, m),
            Msg::MotorCommand(m) => h.mix_message(Service::MotorCommand, m),
            Msg::SensorReading(m) => h.mix_message(Service::SensorReading, m),
            Msg::MuscleState(m) => h.mix_message(Service::MuscleState, m),
            Msg::WorldState(m) => h.mix_message(Service::WorldState, m),
            Msg::Targets(m) => h.mix_message(Service::Targets, m),
            Msg::MotionEvent(m) => h.mix_message(Service::MotionEvent, m),
            Msg::Frame(f) => h.mix_slice(Service::StereoFrame, &f.header, &f.payload),
            Msg::Corrections(c) => h.mix_slice(Service::Corrections, &c.header, &c.payload),
        }
    }
}

/// A stage's schedule on simulated time, as the runtime evaluates it in lockstep.
pub struct Schedule {
    period_ns: u64,
    reached: u64,
}

impl Schedule {
    fn new(s: RtSchedule) -> Self {
        let period_ns = match s {
            RtSchedule::Periodic { period } => period.as_nanos() as u64,
            RtSchedule::Event => 0,
        };
        Self {
            period_ns,
            reached: 0,
        }
    }

    /// A deadline was reached at `sim_ns` (each deadline counts once).
    fn periodic_due(&mut self, sim_ns: u64) -> bool {
        if self.period_ns == 0 {
            return false;
        }
        let reached = sim_ns / self.period_ns;
        if reached > self.reached {
            self.reached = reached;
            true
        } else {
            false
        }
    }
}

/// One stage of the pipeline file, its arguments already substituted.
pub struct StagePlan {
    pub name: String,
    pub binary: String,
    pub args: Vec<String>,
}

/// What an in-process run reports.
pub struct Report {
    pub log_hash: u64,
    pub ticks: u64,
    pub wall_s: f64,
    /// Per stage in file order: name, messages published, log hash.
    pub stages: Vec<(String, u64, u64)>,
    /// The fake hardware's trial outcomes (null without one).
    pub trials: Value,
}

/// Runs the pipeline's stages in one thread until `stop` says so.
pub fn run(plan: &[StagePlan], mut stop: StopRule) -> Result<Report> {
    let mut nodes = Vec::with_capacity(plan.len());
    for p in plan {
        nodes.push(
            stages::build(&p.name, &p.binary, &p.args)
                .with_context(|| format!("stage '{}'", p.name))?,
        );
    }
    let mut hashes = vec![LogHash::EMPTY; nodes.len()];
    let mut published = vec![0u64; nodes.len()];
    let mut out = Vec::new();
    let mut events = Vec::new();
    let started = Instant::now();
    let mut tick = 0u64;
    loop {
        tick += 1;
        let now_ns = tick * TICK_NS;
        events.clear();
        for i in 0..nodes.len() {
            if !nodes[i].due(tick, now_ns) {
                continue;
            }
            out.clear();
            nodes[i]
                .step(tick, now_ns, &mut out)
                .with_context(|| format!("stage '{}' at tick {tick}", plan[i].name))?;
            for msg in &out {
                msg.mix_into(&mut hashes[i]);
                published[i] += 1;
                if let Msg::MotionEvent(e) = msg {
                    events.push(*e);
                }
                for node in nodes.iter_mut() {
                    node.deliver(msg);
                }
            }
        }
        if stop.after_tick(tick, events.iter()) {
            break;
        }
    }
    let trials = nodes
        .iter()
        .map(|n| n.summary())
        .find_map(|s| s.get("trials").cloned())
        .unwrap_or(Value::Null);
    Ok(Report {
        log_hash: LogHash::combine(hashes.iter().map(|h| h.value())),
        ticks: tick,
        wall_s: started.elapsed().as_secs_f64(),
        stages: plan
            .iter()
            .zip(&published)
            .zip(&hashes)
            .map(|((p, n), h)| (p.name.clone(), *n, h.value()))
            .collect(),
        trials,
    })
}
