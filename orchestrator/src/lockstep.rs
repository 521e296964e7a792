//! The supervisor as the pipeline's clock in lockstep mode.
//!
//! It publishes tick k (simulated time k × tick period) and waits until every stage has
//! answered `LockstepDone` k. Stages step only on ticks and read only what was published
//! before the tick began, so every output depends on the configuration and the seeds alone,
//! never on thread timing, core pinning or priorities. The run's `log_hash` combines the
//! stages' own hashes over everything they published, in stage order.

use anyhow::{Result, bail};
use myoflow_runtime::{Keep, LogHash, Publisher, Stage, Subscriber};
use myoflow_schema::{LockstepDone, LockstepTick, Service};
use std::time::{Duration, Instant};

/// Simulated time per tick, ns: the control loop's period.
pub const TICK_NS: u64 = 1_000_000;

/// A stage that answers no tick for this long has hung (wall time; vision steps take
/// milliseconds, so this only fires on a real fault).
const ANSWER_TIMEOUT: Duration = Duration::from_secs(30);

/// The supervisor's side of the lockstep protocol.
pub struct LockstepClock {
    ticks: Publisher<LockstepTick>,
    done: Subscriber<LockstepDone>,
    names: Vec<String>,
    /// The last tick each stage answered (None: not even ready).
    answered: Vec<Option<u64>>,
    hashes: Vec<u64>,
    published: Vec<u64>,
    tick: u64,
}

impl LockstepClock {
    /// The ports, on the supervisor's own stage, before any stage starts (the stages' ready
    /// reports are not replayed to a late subscriber). `names` in stage-index order.
    pub fn new(me: &mut Stage, names: Vec<String>) -> Result<Self> {
        let done = me.subscriber::<LockstepDone>(
            Service::LockstepDone,
            Keep::All(myoflow_runtime::Qos::of(Service::LockstepDone).max_buffer),
        )?;
        me.wake_on(&done)?;
        let ticks = me.publisher::<LockstepTick>(Service::LockstepTick)?;
        let n = names.len();
        Ok(Self {
            ticks,
            done,
            names,
            answered: vec![None; n],
            hashes: vec![LogHash::EMPTY.value(); n],
            published: vec![0; n],
            tick: 0,
        })
    }

    /// Waits until every stage has reported ready (tick 0). `check` is called on every
    /// wake-up (at least every heartbeat period) and fails the wait, e.g. when a child died.
    pub fn wait_ready(&mut self, me: &mut Stage, check: impl FnMut() -> Result<()>) -> Result<()> {
        self.wait_for(0, me, check)
    }

    /// Publishes the next tick and waits for every stage's answer.
    pub fn step(&mut self, me: &mut Stage, check: impl FnMut() -> Result<()>) -> Result<()> {
        self.tick += 1;
        self.ticks.publish(&LockstepTick {
            tick: self.tick,
            sim_time_ns: self.sim_time_ns(),
        })?;
        self.wait_for(self.tick, me, check)
    }

    fn wait_for(
        &mut self,
        tick: u64,
        me: &mut Stage,
        mut check: impl FnMut() -> Result<()>,
    ) -> Result<()> {
        let since = Instant::now();
        loop {
            while let Some(d) = self.done.take()? {
                let i = d.stage_index as usize;
                if i >= self.answered.len() {
                    bail!(
                        "lockstep: an answer from stage index {i}, but the pipeline has {} stages \
                         (two pipelines on one namespace?)",
                        self.answered.len()
                    );
                }
                if d.tick != tick {
                    bail!(
                        "lockstep: stage '{}' answered tick {} while tick {tick} runs",
                        self.names[i],
                        d.tick
                    );
                }
                self.answered[i] = Some(d.tick);
                self.hashes[i] = d.log_hash;
                self.published[i] += u64::from(d.published);
            }
            if self.answered.iter().all(|a| *a == Some(tick)) {
                return Ok(());
            }
            check()?;
            if since.elapsed() > ANSWER_TIMEOUT {
                let late: Vec<&str> = self
                    .answered
                    .iter()
                    .zip(&self.names)
                    .filter(|(a, _)| **a != Some(tick))
                    .map(|(_, n)| n.as_str())
                    .collect();
                bail!(
                    "lockstep: no answer to tick {tick} from {} within {} s",
                    late.join(", "),
                    ANSWER_TIMEOUT.as_secs()
                );
            }
            // Wakes on an answer, or at the latest with the supervisor's own heartbeat.
            if me.wait()?.is_none() {
                bail!("lockstep: the supervisor was asked to stop at tick {tick}");
            }
        }
    }

    /// The last tick every stage has answered.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Simulated time of the current tick, ns.
    pub fn sim_time_ns(&self) -> u64 {
        self.tick * TICK_NS
    }

    /// Each stage's log hash after the last answered tick, in stage order.
    pub fn stage_hashes(&self) -> &[u64] {
        &self.hashes
    }

    /// Messages each stage published over the run, in stage order.
    pub fn published(&self) -> &[u64] {
        &self.published
    }

    /// The run's log hash.
    pub fn log_hash(&self) -> u64 {
        LogHash::combine(self.hashes.iter().copied())
    }
}

/// A log hash as the JSON report prints it.
pub fn hex(hash: u64) -> String {
    format!("{hash:016x}")
}

/// When a lockstep run ends, decided after each tick from what was published at it, so that
/// the multi-process and the in-process run stop at the same tick.
#[derive(Debug, Clone)]
pub struct StopRule {
    /// Stop after this tick (from `--duration`, simulated time).
    last_tick: Option<u64>,
    /// Without a duration: stop this many ticks after the last trial ended (0: never).
    trials: u32,
    ended_at: Option<u64>,
}

/// Ticks after the last trial's end before the run stops: the last samples reach everyone.
const TAIL_TICKS: u64 = 200;

impl StopRule {
    pub fn new(duration_s: Option<f64>, trials: u32) -> Self {
        Self {
            last_tick: duration_s.map(|d| ((d * 1e9) / TICK_NS as f64).round().max(1.0) as u64),
            trials,
            ended_at: None,
        }
    }

    /// Whether the run stops after `tick`, given the motion events published at it.
    pub fn after_tick<'a>(
        &mut self,
        tick: u64,
        events: impl Iterator<Item = &'a myoflow_schema::MotionEvent>,
    ) -> bool {
        for e in events {
            if e.kind == myoflow_schema::MotionEventKind::ENDED
                && self.trials > 0
                && e.trial >= self.trials
            {
                self.ended_at.get_or_insert(tick);
            }
        }
        match (self.last_tick, self.ended_at) {
            (Some(last), _) => tick >= last,
            (None, Some(t)) => tick >= t + TAIL_TICKS,
            (None, None) => false,
        }
    }
}

/// Runs ticks until `stop` says so. After each tick, `after_tick` sees the tick and may
/// drain the supervisor's subscribers (motion events, monitor, recorder) and return the motion
/// events published at it; `check` is polled while a tick is waited for (children alive?).
pub fn drive(
    me: &mut Stage,
    clock: &mut LockstepClock,
    mut stop: StopRule,
    mut check: impl FnMut() -> Result<()>,
    mut after_tick: impl FnMut(u64) -> Result<Vec<myoflow_schema::MotionEvent>>,
) -> Result<()> {
    clock.wait_ready(me, &mut check)?;
    loop {
        clock.step(me, &mut check)?;
        let events = after_tick(clock.tick())?;
        if stop.after_tick(clock.tick(), events.iter()) {
            return Ok(());
        }
    }
}
