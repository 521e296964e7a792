//! `myoflow run --in-process`: the same stage libraries in one process and one thread, in
//! the pipeline file's order, with the lockstep rules of the multi-process run (a stage at
//! tick k sees only what was published before tick k). Its `log_hash` equals the
//! multi-process lockstep run's: that equality is the test that the stage binaries are thin
//! shells over their libraries.

mod inbox;
pub(crate) mod stages;

use crate::lockstep::{StopRule, TICK_NS};
use crate::record::RecordedMessage;
use anyhow::{Context, Result};
use myoflow_runtime::{LogHash, Schedule as RtSchedule, bytes_of, sim_deadline, slice_bytes};
use myoflow_schema::{
    CorrectionsHeader, FrameHeader, MotionEvent, MotorCommand, MuscleRef, MuscleState,
    SensorReading, Service, Targets, WorldState,
};
use serde_json::Value;
use std::time::Instant;

pub use inbox::Slice;
pub use stages::outputs_of;

/// A message on the in-process bus.
// By value: each lives for a tick or two in an inbox, and boxing would only add an
// allocation per message to a mode that exists to be simple.
#[allow(clippy::large_enum_variant)]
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
    /// The service the message goes out on.
    pub fn service(&self) -> Service {
        match self {
            Msg::MuscleRef(_) => Service::MuscleRef,
            Msg::MotorCommand(_) => Service::MotorCommand,
            Msg::SensorReading(_) => Service::SensorReading,
            Msg::MuscleState(_) => Service::MuscleState,
            Msg::WorldState(_) => Service::WorldState,
            Msg::Targets(_) => Service::Targets,
            Msg::MotionEvent(_) => Service::MotionEvent,
            Msg::Frame(_) => Service::StereoFrame,
            Msg::Corrections(_) => Service::Corrections,
        }
    }

    /// The wire bytes: the message (a slice's user header), and a slice's payload.
    fn parts(&self) -> (&[u8], &[u8]) {
        match self {
            Msg::MuscleRef(m) => (bytes_of(m), &[]),
            Msg::MotorCommand(m) => (bytes_of(m), &[]),
            Msg::SensorReading(m) => (bytes_of(m), &[]),
            Msg::MuscleState(m) => (bytes_of(m), &[]),
            Msg::WorldState(m) => (bytes_of(m), &[]),
            Msg::Targets(m) => (bytes_of(m), &[]),
            Msg::MotionEvent(m) => (bytes_of(m), &[]),
            Msg::Frame(f) => (bytes_of(&f.header), slice_bytes(&f.payload)),
            Msg::Corrections(c) => (bytes_of(&c.header), slice_bytes(&c.payload)),
        }
    }

    /// The wire bytes in one piece (what a recording holds).
    pub fn bytes(&self) -> Vec<u8> {
        let (h, p) = self.parts();
        [h, p].concat()
    }

    /// A recorded message back as a bus message (None: not a data service or malformed).
    pub fn from_recorded(m: &RecordedMessage) -> Option<Msg> {
        Some(match m.service {
            Service::MuscleRef => Msg::MuscleRef(m.decode()?),
            Service::MotorCommand => Msg::MotorCommand(m.decode()?),
            Service::SensorReading => Msg::SensorReading(m.decode()?),
            Service::MuscleState => Msg::MuscleState(m.decode()?),
            Service::WorldState => Msg::WorldState(m.decode()?),
            Service::Targets => Msg::Targets(m.decode()?),
            Service::MotionEvent => Msg::MotionEvent(m.decode()?),
            Service::StereoFrame => {
                let (header, payload) = m.split::<FrameHeader>()?;
                Msg::Frame(Slice {
                    header,
                    payload: payload.to_vec(),
                })
            }
            Service::Corrections => {
                let (header, payload) = m.split::<CorrectionsHeader>()?;
                if payload.len() % 8 != 0 {
                    return None;
                }
                Msg::Corrections(Slice {
                    header,
                    payload: payload
                        .chunks_exact(8)
                        .map(|b| f64::from_le_bytes(b.try_into().unwrap_or([0; 8])))
                        .collect(),
                })
            }
            _ => return None,
        })
    }

    /// The tick stamped in the message's header: every schema message starts with its
    /// `Header`, whose first field is the tick (schema/src/header.rs).
    pub fn tick(&self) -> u64 {
        let (h, _) = self.parts();
        h.get(..8)
            .and_then(|b| b.try_into().ok())
            .map_or(0, u64::from_le_bytes)
    }

    /// Folds the message into a stage's log hash exactly as the runtime's publishers do.
    fn mix_into(&self, h: &mut LogHash) {
        let (header, payload) = self.parts();
        h.mix_parts(self.service(), header, payload);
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

    /// A deadline was reached at `sim_ns` (each deadline counts once), as the runtime decides.
    fn periodic_due(&mut self, sim_ns: u64) -> bool {
        sim_deadline(self.period_ns, &mut self.reached, sim_ns).is_some()
    }
}

/// One stage of the pipeline file, its arguments already substituted.
pub struct StagePlan {
    pub name: String,
    pub binary: String,
    pub args: Vec<String>,
}

impl StagePlan {
    /// The stages of a supervisor's plan, with the arguments the processes would get.
    pub fn all_of(plan: &crate::supervise::Plan) -> Vec<StagePlan> {
        plan.stages
            .iter()
            .map(|s| StagePlan {
                name: s.spec.name.clone(),
                binary: s.spec.binary.clone(),
                args: s.args.clone(),
            })
            .collect()
    }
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

/// The stages of a pipeline in one thread, stepped tick by tick.
pub struct Runner {
    names: Vec<String>,
    /// None: a stage that does not run (replay feeds its outputs from a recording).
    nodes: Vec<Option<Box<dyn stages::Node>>>,
    hashes: Vec<LogHash>,
    published: Vec<u64>,
    tick: u64,
    out: Vec<Msg>,
}

impl Runner {
    /// Builds the stages `active` selects (by position in `plan`).
    pub fn new(plan: &[StagePlan], active: impl Fn(usize) -> bool) -> Result<Self> {
        let mut nodes = Vec::with_capacity(plan.len());
        for (i, p) in plan.iter().enumerate() {
            nodes.push(if active(i) {
                Some(
                    stages::build(&p.name, &p.binary, &p.args)
                        .with_context(|| format!("stage '{}'", p.name))?,
                )
            } else {
                None
            });
        }
        Ok(Self {
            names: plan.iter().map(|p| p.name.clone()).collect(),
            hashes: vec![LogHash::EMPTY; nodes.len()],
            published: vec![0; nodes.len()],
            nodes,
            tick: 0,
            out: Vec::new(),
        })
    }

    /// One tick: `feed` (messages of stages that do not run, stamped with this tick) is
    /// delivered first, then every running stage that is due steps in file order;
    /// `published` sees each output with its stage's index.
    pub fn tick(&mut self, feed: &[Msg], mut published: impl FnMut(usize, &Msg)) -> Result<u64> {
        self.tick += 1;
        let (tick, now_ns) = (self.tick, self.tick * TICK_NS);
        for msg in feed {
            for node in self.nodes.iter_mut().flatten() {
                node.deliver(msg);
            }
        }
        for i in 0..self.nodes.len() {
            let Some(node) = self.nodes[i].as_mut() else {
                continue;
            };
            if !node.due(tick, now_ns) {
                continue;
            }
            self.out.clear();
            node.step(tick, now_ns, &mut self.out)
                .with_context(|| format!("stage '{}' at tick {tick}", self.names[i]))?;
            for msg in &self.out {
                msg.mix_into(&mut self.hashes[i]);
                self.published[i] += 1;
                published(i, msg);
                for node in self.nodes.iter_mut().flatten() {
                    node.deliver(msg);
                }
            }
        }
        Ok(tick)
    }

    /// The fake hardware's trial outcomes (null without one).
    pub fn trials(&self) -> Value {
        self.nodes
            .iter()
            .flatten()
            .map(|n| n.summary())
            .find_map(|s| s.get("trials").cloned())
            .unwrap_or(Value::Null)
    }
}

/// Runs the pipeline's stages in one thread until `stop` says so.
pub fn run(plan: &[StagePlan], mut stop: StopRule) -> Result<Report> {
    let mut runner = Runner::new(plan, |_| true)?;
    let started = Instant::now();
    let mut events = Vec::new();
    loop {
        events.clear();
        let tick = runner.tick(&[], |_, msg| {
            if let Msg::MotionEvent(e) = msg {
                events.push(*e);
            }
        })?;
        if stop.after_tick(tick, events.iter()) {
            break;
        }
    }
    Ok(Report {
        log_hash: LogHash::combine(runner.hashes.iter().map(|h| h.value())),
        ticks: runner.tick,
        wall_s: started.elapsed().as_secs_f64(),
        stages: plan
            .iter()
            .zip(&runner.published)
            .zip(&runner.hashes)
            .map(|((p, n), h)| (p.name.clone(), *n, h.value()))
            .collect(),
        trials: runner.trials(),
    })
}
