//! The in-process executor: every stage of a pipeline in one thread, stepped tick by tick on
//! simulated time under the lockstep rules of the process runtime, driving the very
//! [`StageDef`]s the stage binaries run.
//!
//! A stage steps at tick k when its schedule is due in simulated time ([`sim_deadline`]) or
//! an input it wakes on holds samples from before k, exactly as [`crate::Stage`] decides in
//! lockstep; its subscribers read through the same [`crate::ports::Gate`], so it sees only
//! what was published before k. Stages step in the order they were added; what a step sends
//! is delivered at once (the gate holds it back until the next tick) and folded into the
//! stage's log hash as the runtime's publishers fold it.

mod bus;
#[cfg(test)]
mod tests;

pub use self::bus::{BusPorts, Owned, OwnedSlice, WireMsg};

use self::bus::{Bus, Wiring};
use crate::ExitCause;
use crate::config::StageConfig;
use crate::log_hash::LogHash;
use crate::stage::{Inputs, Tick, Wake, sim_deadline};
use crate::stats::Shared;
use crate::task::{Ctx, Flow, Host, StageDef, Task, TaskError};
use myoflow_schema::{Service, StageHealth};
use serde_json::Value;
use std::cell::RefCell;
use std::rc::Rc;

/// One stage as the runner holds it (object-safe over the stage's task type).
trait Hosted {
    /// Steps at `tick` if due; what it sent is in its outbox.
    fn step_at(&mut self, tick: u64, sim_ns: u64) -> Result<(), TaskError>;
    fn shutdown(&mut self, sim_ns: u64) -> Result<(), TaskError>;
    fn summary(&self) -> Value;
    fn wiring(&self) -> &Wiring;
}

/// Simulated time as a step's [`Host`].
struct SimClock {
    now_ns: u64,
    tick: Option<u64>,
}

impl Host for SimClock {
    fn now_ns(&self) -> u64 {
        self.now_ns
    }
    fn lockstep_tick(&self) -> Option<u64> {
        self.tick
    }
    fn set_health(&mut self, _health: StageHealth) {}
    /// Simulated time keeps the lockstep grid.
    fn align_deadlines(&mut self, _at_ns: u64) -> Result<bool, crate::Error> {
        Ok(false)
    }
}

struct Stage<T: Task> {
    task: T,
    wiring: Wiring,
    period_ns: u64,
    /// Deadlines reached so far (see [`sim_deadline`]).
    reached: u64,
    stopped: bool,
}

impl<T: Task> Hosted for Stage<T> {
    fn step_at(&mut self, tick: u64, sim_ns: u64) -> Result<(), TaskError> {
        if self.stopped {
            return Ok(());
        }
        self.wiring.shared.step_tick.set(Some(tick));
        // As `Stage::poll_lockstep`: the deadline first, then the inputs it wakes on.
        let due = sim_deadline(self.period_ns, &mut self.reached, sim_ns).map(|missed| Tick {
            index: tick,
            deadline_ns: self.reached * self.period_ns,
            missed,
        });
        let mut inputs = 0u64;
        for (i, gate) in self.wiring.wakes.iter().enumerate() {
            if gate.pending() {
                inputs |= 1 << i;
            }
        }
        if due.is_none() && inputs == 0 {
            return Ok(());
        }
        let wake = Wake {
            now_ns: sim_ns,
            tick: due,
            inputs: Inputs(inputs),
        };
        let mut clock = SimClock {
            now_ns: sim_ns,
            tick: Some(tick),
        };
        if self.task.step(&mut Ctx::new(wake, &mut clock))? == Flow::Stop {
            self.stopped = true;
        }
        Ok(())
    }

    fn shutdown(&mut self, sim_ns: u64) -> Result<(), TaskError> {
        let wake = Wake {
            now_ns: sim_ns,
            tick: None,
            inputs: Inputs::default(),
        };
        let mut clock = SimClock {
            now_ns: sim_ns,
            tick: None,
        };
        self.task
            .shutdown(&mut Ctx::new(wake, &mut clock), ExitCause::Finished)
    }

    fn summary(&self) -> Value {
        serde_json::to_value(self.task.summary()).unwrap_or(Value::Null)
    }

    fn wiring(&self) -> &Wiring {
        &self.wiring
    }
}

/// A pipeline's stages in one thread.
pub struct Runner {
    tick_ns: u64,
    bus: Rc<RefCell<Bus>>,
    names: Vec<String>,
    /// None: a stage that does not run (replay feeds its outputs from a recording).
    stages: Vec<Option<Box<dyn Hosted>>>,
    hashes: Vec<LogHash>,
    published: Vec<u64>,
    tick: u64,
    out: Vec<WireMsg>,
}

impl Runner {
    /// A runner whose tick k is at simulated time k · `tick_ns`.
    pub fn new(tick_ns: u64) -> Self {
        Self {
            tick_ns,
            bus: Rc::default(),
            names: Vec::new(),
            stages: Vec::new(),
            hashes: Vec::new(),
            published: Vec::new(),
            tick: 0,
            out: Vec::new(),
        }
    }

    /// Builds stage `D` from `args` (its binary's command line, without the program name)
    /// as the stage's process would, and adds it after the others.
    pub fn add<D: StageDef>(&mut self, name: &str, args: &[String]) -> Result<(), TaskError>
    where
        D::Task<BusPorts>: 'static,
    {
        let argv = std::iter::once(D::NAME.to_owned()).chain(args.iter().cloned());
        let parsed = <D::Args as clap::Parser>::try_parse_from(argv)
            .map_err(|e| format!("{}: arguments {args:?}: {e}", D::NAME))?;
        let prepared = D::prepare(&parsed)?;
        let config: StageConfig = D::stage_args(&parsed).config(name, D::SCHEDULE)?;
        let period_ns = config.schedule.period_ns();
        let shared = Rc::new(Shared::default());
        let mut ports = BusPorts {
            config,
            wiring: Wiring {
                bus: self.bus.clone(),
                shared,
                wakes: Vec::new(),
                outbox: Rc::default(),
                outputs: Vec::new(),
            },
        };
        let task = D::build(prepared, &mut ports)?;
        self.push(
            name,
            Some(Box::new(Stage {
                task,
                wiring: ports.wiring,
                period_ns,
                reached: 0,
                stopped: false,
            })),
        );
        Ok(())
    }

    /// A stage that does not run: its place in the order, no ports.
    pub fn add_idle(&mut self, name: &str) {
        self.push(name, None);
    }

    fn push(&mut self, name: &str, stage: Option<Box<dyn Hosted>>) {
        self.names.push(name.to_owned());
        self.stages.push(stage);
        self.hashes.push(LogHash::EMPTY);
        self.published.push(0);
    }

    /// One tick: `feed` (messages of stages that do not run, stamped with this tick) is
    /// delivered first, then every running stage that is due steps in order; `published`
    /// sees each message sent with its stage's index.
    pub fn tick(
        &mut self,
        feed: &[WireMsg],
        mut published: impl FnMut(usize, &WireMsg),
    ) -> Result<u64, TaskError> {
        self.tick += 1;
        let (tick, now_ns) = (self.tick, self.tick * self.tick_ns);
        for msg in feed {
            self.bus.borrow().deliver(msg);
        }
        for i in 0..self.stages.len() {
            let Some(stage) = self.stages[i].as_mut() else {
                continue;
            };
            stage
                .step_at(tick, now_ns)
                .map_err(|e| format!("stage '{}' at tick {tick}: {e}", self.names[i]))?;
            self.out.clear();
            self.out.append(&mut stage.wiring().outbox.borrow_mut());
            for msg in &self.out {
                let (header, payload) = msg.parts();
                self.hashes[i].mix_parts(msg.service, header, payload);
                self.published[i] += 1;
                published(i, msg);
                self.bus.borrow().deliver(msg);
            }
        }
        Ok(tick)
    }

    /// The running stages' shutdowns, in `order` (indices; the supervisor's stop order),
    /// after the last tick: what one sends then (the motor driver's safe stop) reaches the
    /// stages shut down after it, outside lockstep and in no log hash, as in the process run.
    pub fn shutdown(&mut self, order: &[usize]) -> Result<(), TaskError> {
        let now_ns = self.tick * self.tick_ns;
        for &i in order {
            let Some(stage) = self.stages.get_mut(i).and_then(|s| s.as_mut()) else {
                continue;
            };
            // The clock has stopped: the gates pass everything sent so far.
            stage.wiring().shared.step_tick.set(None);
            stage
                .shutdown(now_ns)
                .map_err(|e| format!("stage '{}' shutting down: {e}", self.names[i]))?;
            self.out.clear();
            self.out.append(&mut stage.wiring().outbox.borrow_mut());
            for msg in &self.out {
                self.bus.borrow().deliver(msg);
            }
        }
        Ok(())
    }

    /// Ticks run so far.
    pub fn ticks(&self) -> u64 {
        self.tick
    }

    /// The run's log hash: every stage's combined, as the supervisor combines them.
    pub fn log_hash(&self) -> u64 {
        LogHash::combine(self.hashes.iter().map(|h| h.value()))
    }

    /// Per stage in order: name, messages published, log hash.
    pub fn stages(&self) -> Vec<(String, u64, u64)> {
        self.names
            .iter()
            .zip(&self.published)
            .zip(&self.hashes)
            .map(|((n, p), h)| (n.clone(), *p, h.value()))
            .collect()
    }

    /// The services stage `i` publishes (none for an idle stage).
    pub fn outputs(&self, i: usize) -> &[Service] {
        self.stages
            .get(i)
            .and_then(|s| s.as_ref())
            .map_or(&[], |s| &s.wiring().outputs)
    }

    /// Each running stage's summary (`extra` of its summary line), in order.
    pub fn summaries(&self) -> Vec<Value> {
        self.stages.iter().flatten().map(|s| s.summary()).collect()
    }
}
