//! The in-process executor's lockstep rules on two toy stages: a 2 ms periodic producer and
//! an event-driven consumer that wakes on its samples.

use super::*;
use crate::task::io::{Ports, Reader, Sendable, Trigger, Writer};
use crate::{Keep, Schedule, StageArgs};
use myoflow_schema::{MuscleRef, MuscleState};
use std::time::Duration;

#[derive(clap::Parser)]
struct ToyArgs {
    #[command(flatten)]
    stage: StageArgs,
}

/// Publishes a `MuscleRef` stamped with its tick every 2 ms; on shutdown one more, cycle
/// `u64::MAX`.
struct Producer;

struct ProducerTask<P: Ports> {
    out: P::Pub<MuscleRef>,
    sent: u64,
}

impl StageDef for Producer {
    type Args = ToyArgs;
    type Prepared = ();
    type Task<P: Ports> = ProducerTask<P>;
    const NAME: &'static str = "producer";
    const SCHEDULE: Schedule = Schedule::Periodic {
        period: Duration::from_millis(2),
    };
    fn stage_args(args: &ToyArgs) -> &StageArgs {
        &args.stage
    }
    fn prepare(_: &ToyArgs) -> Result<(), TaskError> {
        Ok(())
    }
    fn build<P: Ports>((): (), ports: &mut P) -> Result<ProducerTask<P>, TaskError> {
        Ok(ProducerTask {
            out: ports.publisher(Service::MuscleRef)?,
            sent: 0,
        })
    }
}

impl<P: Ports> Task for ProducerTask<P> {
    type Summary = u64;
    fn step(&mut self, ctx: &mut Ctx<'_>) -> Result<Flow, TaskError> {
        let Some(tick) = ctx.wake.tick else {
            return Ok(Flow::Continue);
        };
        let mut r = self.out.loan()?;
        r.header.tick = tick.index;
        r.cycle = tick.deadline_ns;
        r.send()?;
        self.sent += 1;
        Ok(Flow::Continue)
    }
    fn shutdown(&mut self, _: &mut Ctx<'_>, _: ExitCause) -> Result<(), TaskError> {
        let mut r = MuscleRef::zeroed();
        r.header.tick = u64::MAX;
        r.cycle = u64::MAX;
        Ok(self.out.publish(&r)?)
    }
    fn summary(&self) -> u64 {
        self.sent
    }
}

/// Wakes on each `MuscleRef`; records (its tick, the sample's tick); echoes a `MuscleState`.
struct Consumer;

struct ConsumerTask<P: Ports> {
    refs: P::Sub<MuscleRef>,
    echo: P::Pub<MuscleState>,
    seen: Vec<(u64, u64)>,
    last_cycle: u64,
}

impl StageDef for Consumer {
    type Args = ToyArgs;
    type Prepared = ();
    type Task<P: Ports> = ConsumerTask<P>;
    const NAME: &'static str = "consumer";
    const SCHEDULE: Schedule = Schedule::Event;
    fn stage_args(args: &ToyArgs) -> &StageArgs {
        &args.stage
    }
    fn prepare(_: &ToyArgs) -> Result<(), TaskError> {
        Ok(())
    }
    fn build<P: Ports>((): (), ports: &mut P) -> Result<ConsumerTask<P>, TaskError> {
        Ok(ConsumerTask {
            refs: ports.subscriber(Service::MuscleRef, Keep::All(8), Trigger::Wake)?,
            echo: ports.publisher(Service::MuscleState)?,
            seen: Vec::new(),
            last_cycle: 0,
        })
    }
}

impl<P: Ports> Task for ConsumerTask<P> {
    type Summary = (Vec<(u64, u64)>, u64);
    fn step(&mut self, ctx: &mut Ctx<'_>) -> Result<Flow, TaskError> {
        let tick = ctx.lockstep_tick().unwrap_or(0);
        while let Some(r) = self.refs.take()? {
            self.seen.push((tick, r.header.tick));
            let mut s = self.echo.loan()?;
            s.header = r.header;
            s.header.tick = tick;
            s.send()?;
        }
        Ok(Flow::Continue)
    }
    fn shutdown(&mut self, _: &mut Ctx<'_>, _: ExitCause) -> Result<(), TaskError> {
        if let Some(r) = self.refs.take_latest()? {
            self.last_cycle = r.cycle;
        }
        Ok(())
    }
    fn summary(&self) -> (Vec<(u64, u64)>, u64) {
        (self.seen.clone(), self.last_cycle)
    }
}

fn run(order: [&str; 2], ticks: u64) -> (Runner, Vec<(usize, Service, u64)>) {
    let mut runner = Runner::new(1_000_000);
    for name in order {
        match name {
            "producer" => runner.add::<Producer>(name, &[]).unwrap(),
            _ => runner.add::<Consumer>(name, &[]).unwrap(),
        }
    }
    let mut log = Vec::new();
    for _ in 0..ticks {
        runner
            .tick(&[], |i, m| log.push((i, m.service, m.tick())))
            .unwrap();
    }
    (runner, log)
}

#[test]
fn a_stage_sees_only_what_was_published_before_its_tick_whatever_the_order() {
    for order in [["producer", "consumer"], ["consumer", "producer"]] {
        let (runner, log) = run(order, 10);
        let summaries = runner.summaries();
        let consumer = summaries
            .iter()
            .find(|s| s.is_array())
            .expect("the consumer's summary");
        let seen: Vec<(u64, u64)> = serde_json::from_value(consumer[0].clone()).unwrap();
        // Produced at ticks 2, 4, …, 10 (every 2 ms of simulated time); each is seen at the
        // next tick, never at its own, in either stage order.
        assert_eq!(seen, vec![(3, 2), (5, 4), (7, 6), (9, 8)], "{order:?}");
        let produced: Vec<u64> = log
            .iter()
            .filter(|(_, s, _)| *s == Service::MuscleRef)
            .map(|(_, _, t)| *t)
            .collect();
        assert_eq!(produced, vec![2, 4, 6, 8, 10]);
        let (_, per_stage) = (runner.ticks(), runner.stages());
        let published: u64 = per_stage.iter().map(|(_, n, _)| n).sum();
        assert_eq!(published, 9);
    }
}

#[test]
fn the_log_hash_depends_on_what_was_sent_not_on_the_stage_order() {
    let (a, _) = run(["producer", "consumer"], 12);
    let (b, _) = run(["consumer", "producer"], 12);
    let per = |r: &Runner| {
        let mut v: Vec<(String, u64)> = r.stages().into_iter().map(|(n, _, h)| (n, h)).collect();
        v.sort();
        v
    };
    assert_eq!(per(&a), per(&b));
    let (c, _) = run(["producer", "consumer"], 13);
    assert_ne!(per(&a), per(&c), "one more tick, one more sample");
}

#[test]
fn shutdown_runs_in_the_given_order_and_delivers_what_it_sends() {
    let (mut runner, _) = run(["producer", "consumer"], 4);
    // The producer's last message (sent in its shutdown) reaches the consumer shut down
    // after it, the gate passing everything after the last tick.
    runner.shutdown(&[0, 1]).unwrap();
    let s = runner.summaries();
    assert_eq!(s[1][1], u64::MAX);
    let (mut runner, _) = run(["producer", "consumer"], 4);
    runner.shutdown(&[1, 0]).unwrap();
    assert_ne!(
        runner.summaries()[1][1],
        u64::MAX,
        "shut down before it was sent"
    );
}

#[test]
fn a_message_of_the_wrong_size_is_an_error_not_a_misread() {
    let mut runner = Runner::new(1_000_000);
    runner.add::<Consumer>("consumer", &[]).unwrap();
    let bad = WireMsg::recorded(Service::MuscleRef, &[0u8; 12]);
    let err = runner.tick(&[bad], |_, _| {}).unwrap_err();
    assert!(err.to_string().contains("12 bytes"), "{err}");
}
