//! The stage: one iceoryx2 node, its ports, and the loop that wakes it.
//!
//! This module holds what every stage has whichever clock drives it: the node and its
//! ports, the inputs it wakes on, the epoll all wake-ups come through, and the bookkeeping
//! of a step (processing time, input age). The two clocks are written apart, each beside
//! its own rules: `realtime_clock` (deadlines on CLOCK_MONOTONIC, timerfd or busy-poll)
//! and `lockstep` (the supervisor's ticks on simulated time); the heartbeat is in
//! `heartbeat`, and the iceoryx2 builders every port is made with in [`crate::services`].

mod heartbeat;
mod lockstep;
mod realtime_clock;

pub use self::lockstep::sim_deadline;

use self::lockstep::Lockstep;
use crate::config::{Clock, Schedule, StageConfig};
use crate::log_hash::LogHash;
use crate::ports::{
    Input, PendingProbe, PortCtx, Publisher, SlicePublisher, SliceSubscriber, Subscriber,
};
use crate::qos::Keep;
use crate::realtime::{self, RealtimeStatus};
use crate::services::{
    Ipc, create_node, make_listener, make_publisher, make_slice_publisher, make_slice_subscriber,
    make_subscriber, names_of,
};
use crate::stats::{Histograms, Lateness, Shared};
use crate::waker::{
    StopHandle, TOKEN_LOCKSTEP, TOKEN_SIGNAL, TOKEN_STOP, TOKEN_TIMER, Waker, monotonic_ns,
};
use crate::wire::{Element, Message};
use crate::{Error, signals};
use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::FileDescriptorBased;
use myoflow_schema::{Heartbeat, Service, ServiceName, StageHealth};
use std::cell::Cell;
use std::mem::ManuallyDrop;
use std::rc::Rc;

/// Most inputs one stage can wake on (bits of [`Inputs`]).
pub const MAX_INPUTS: usize = 64;

/// Drains of one listener per wake-up, at most: see [`drain_listener`].
const DRAIN_ROUNDS: u32 = 4;

/// How often a wake-up drains the listeners that did not fire as well, ns: see
/// [`Stage::service_epoll`]. 10 ms: a lost notification costs at most that (or the time to
/// the next heartbeat, for a stage that nothing else wakes), and a 1 kHz loop pays the extra
/// drains on one cycle in ten.
const RECOVERY_PERIOD_NS: u64 = 10_000_000;

/// An input registered with [`Stage::wake_on`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct InputId(u8);

impl InputId {
    /// Position in registration order (0 = first `wake_on`).
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// The set of inputs that have new samples.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Inputs(pub(crate) u64);

impl Inputs {
    pub fn contains(self, id: InputId) -> bool {
        self.0 & (1 << id.0) != 0
    }

    pub fn is_empty(self) -> bool {
        self.0 == 0
    }
}

/// A deadline (periodic mode) or a supervisor tick (lockstep mode).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// Periodic: number of deadlines since the loop started (1 = first); lockstep: the tick
    /// number from the supervisor.
    pub index: u64,
    /// The deadline this wake-up serves, ns on the pipeline clock (lockstep: the tick's
    /// simulated time).
    pub deadline_ns: u64,
    /// Deadlines that passed without a step since the previous tick (they are skipped, not
    /// run late one after another).
    pub missed: u64,
}

/// Why [`Stage::wait`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Wake {
    /// The pipeline clock at the wake-up, ns (monotonic; lockstep: simulated time).
    pub now_ns: u64,
    /// Set when a deadline or lockstep tick is due: run one cycle.
    pub tick: Option<Tick>,
    /// Inputs (registered with [`Stage::wake_on`]) that received samples.
    pub inputs: Inputs,
}

/// How a registered input wakes the stage.
enum Source {
    /// Event-driven: the listener's fd is in the epoll, drained on each wake-up.
    Listener(Box<Listener<Ipc>>),
    /// Busy-poll: the subscriber's queue is read on every spin; no listener, so publishers'
    /// notify has nobody to send to and costs no syscall.
    Probe(PendingProbe),
}

struct StepStart {
    mono_ns: u64,
    now_ns: u64,
    /// Real-time periodic tick: when the step must be complete (its deadline + one period),
    /// CLOCK_MONOTONIC ns; None for input wake-ups and in lockstep.
    complete_by_ns: Option<u64>,
}

/// One stage process's runtime: its iceoryx2 node, its wake-up sources, its heartbeat and
/// statistics. Build it first, create the ports from it, then loop on [`Stage::wait`].
pub struct Stage {
    // Drop order = field order: ports before the node.
    lockstep: Option<Lockstep>,
    heartbeat: ManuallyDrop<Publisher<Heartbeat>>,
    sources: Vec<Source>,
    /// Some input has a listener although the stage busy-polls (an `Input` without a probe):
    /// epoll on every spin then.
    listener_inputs: bool,
    spins: u32,
    /// When a wake-up next drains the listeners that did not fire too, ns (monotonic).
    next_recovery_ns: u64,
    waker: Waker,
    hist: Histograms,
    shared: Rc<Shared>,
    node: ManuallyDrop<Node<Ipc>>,
    names: ServiceName,
    config: StageConfig,
    stage: Rc<str>,
    realtime: RealtimeStatus,
    template: Heartbeat,
    started: bool,
    stopped: bool,
    step: Option<StepStart>,
    steps: u64,
    tick_index: u64,
    deadline_misses: u64,
    /// Overruns and late wake-ups (real-time periodic; see [`Lateness`]).
    lateness: Lateness,
    t0_ns: u64,
    period_ns: u64,
    /// Busy-poll periodic mode: the next deadline, ns on CLOCK_MONOTONIC (compared with the
    /// clock on every spin instead of reading a timerfd).
    next_deadline_ns: u64,
    next_heartbeat_ns: u64,
    heartbeat_seq: u64,
    health: StageHealth,
}

impl Stage {
    /// Installs the SIGINT/SIGTERM handling, applies CPU pinning and priority (warning once if
    /// not permitted), creates the node `myoflow/<namespace>/<name>` and the heartbeat.
    pub fn new(config: StageConfig) -> Result<Stage, Error> {
        let signal_fd = signals::install();
        if config.name.is_empty() {
            return Err(Error::Config("the stage name is empty".into()));
        }
        if config.heartbeat_period.is_zero() {
            return Err(Error::Config(format!(
                "stage {:?}: heartbeat period is zero",
                config.name
            )));
        }
        let period_ns = match config.schedule {
            Schedule::Periodic { period } => {
                if period.is_zero() {
                    return Err(Error::Config(format!(
                        "stage {:?}: periodic schedule with a zero period",
                        config.name
                    )));
                }
                period.as_nanos() as u64
            }
            _ => 0,
        };
        let names = names_of(&config.namespace)?;
        let stage: Rc<str> = Rc::from(config.name.as_str());
        // Pinned now, SCHED_FIFO only when the loop starts (`start`): what a stage does before
        // its loop (the fake hardware settles its plant for ~0.1 s) must not run at real-time
        // priority, where it starved the other 1 kHz stages on the same CPU (a 120 ms stall,
        // ~120 skipped deadlines each, measured on the development VM).
        let realtime = realtime::apply(config.cpu, None);
        realtime::settle(&config.name, config.require_realtime, &realtime)?;

        let node = create_node(&config)?;
        let waker = Waker::new(&stage, signal_fd)?;
        let shared = Rc::new(Shared::default());
        let hist = Histograms::new()
            .map_err(|e| Error::Config(format!("stage {stage:?}: histogram: {e}")))?;
        let heartbeat = make_publisher::<Heartbeat>(
            &node,
            &names,
            Service::Heartbeat,
            PortCtx {
                shared: shared.clone(),
                stage: stage.clone(),
                service: Service::Heartbeat,
                counted: false,
                last_seq: Cell::new(0),
                sampled: false,
            },
        )?;
        let lockstep = match config.clock {
            Clock::Lockstep { stage_index } => Some(Lockstep::open(
                &node,
                &names,
                &shared,
                &stage,
                &waker,
                stage_index,
            )?),
            Clock::Realtime => None,
        };
        Ok(Stage {
            lockstep,
            heartbeat: ManuallyDrop::new(heartbeat),
            sources: Vec::with_capacity(MAX_INPUTS),
            listener_inputs: false,
            spins: 0,
            next_recovery_ns: 0,
            waker,
            hist,
            shared,
            node: ManuallyDrop::new(node),
            names,
            template: Heartbeat {
                restarts: config.restarts,
                ..Heartbeat::new(&config.name, std::process::id())
            },
            config,
            stage,
            realtime,
            started: false,
            stopped: false,
            step: None,
            steps: 0,
            tick_index: 0,
            deadline_misses: 0,
            lateness: Lateness::default(),
            t0_ns: 0,
            period_ns,
            next_deadline_ns: 0,
            next_heartbeat_ns: 0,
            heartbeat_seq: 0,
            health: StageHealth::STARTING,
        })
    }

    fn ctx(&self, service: Service) -> PortCtx {
        PortCtx {
            shared: self.shared.clone(),
            stage: self.stage.clone(),
            service,
            counted: true,
            last_seq: Cell::new(0),
            sampled: false,
        }
    }

    /// A subscriber's context: its counts prepared, its gaps superseded if `keep` samples.
    fn input_ctx(&self, service: Service, keep: Keep) -> Result<PortCtx, Error> {
        let sampled = keep == Keep::Sampled;
        self.shared.prepare_gap_counts(service, sampled);
        self.shared.prepare_hop(service).map_err(|e| {
            Error::Config(format!(
                "stage {:?}: hop histogram of {service:?}: {e}",
                &*self.stage
            ))
        })?;
        Ok(PortCtx {
            sampled,
            ..self.ctx(service)
        })
    }

    /// A publisher of a fixed-size message on `service` (counted in messages out).
    pub fn publisher<T: Message>(&self, service: Service) -> Result<Publisher<T>, Error> {
        make_publisher(&self.node, &self.names, service, self.ctx(service))
    }

    /// A publisher of `[E]` slices of at most `max_len` elements with user header `H`.
    pub fn slice_publisher<E: Element, H: Message>(
        &self,
        service: Service,
        max_len: usize,
    ) -> Result<SlicePublisher<E, H>, Error> {
        make_slice_publisher(&self.node, &self.names, service, max_len, self.ctx(service))
    }

    /// A subscriber of a fixed-size message on `service` (counted in messages in).
    pub fn subscriber<T: Message>(
        &self,
        service: Service,
        keep: Keep,
    ) -> Result<Subscriber<T>, Error> {
        let ctx = self.input_ctx(service, keep)?;
        make_subscriber(&self.node, &self.names, service, keep, ctx)
    }

    /// A subscriber of `[E]` slices with user header `H`.
    pub fn slice_subscriber<E: Element, H: Message>(
        &self,
        service: Service,
        keep: Keep,
    ) -> Result<SliceSubscriber<E, H>, Error> {
        let ctx = self.input_ctx(service, keep)?;
        make_slice_subscriber(&self.node, &self.names, service, keep, ctx)
    }

    /// Makes new samples on `input` wake [`Stage::wait`] (reported in [`Wake::inputs`]).
    ///
    /// In busy-poll mode no listener is created: the stage reads the subscriber's queue on
    /// every spin, so an input is reported for as long as samples are queued (drain it after
    /// each wake-up, as event-driven stages do anyway).
    pub fn wake_on(&mut self, input: &impl Input) -> Result<InputId, Error> {
        let service = input.service();
        let index = self.sources.len();
        if index >= MAX_INPUTS {
            return Err(Error::Config(format!(
                "stage {:?}: more than {MAX_INPUTS} inputs to wake on",
                &*self.stage
            )));
        }
        // Lockstep stages look at their queues once per tick, never wake on a notification:
        // what a stage sees then cannot depend on when a notification arrived.
        if (self.config.busy_poll || self.lockstep.is_some())
            && let Some(probe) = input.pending_probe()
        {
            self.sources.push(Source::Probe(probe));
            return Ok(InputId(index as u8));
        }
        if self.lockstep.is_some() {
            return Err(Error::Config(format!(
                "stage {:?}: input on {:?} cannot be polled per lockstep tick",
                &*self.stage, service
            )));
        }
        let listener = make_listener(&self.node, &self.names, service, &self.stage)?;
        // SAFETY: the fd stays open as long as the listener, which the stage owns.
        self.waker.add(
            unsafe { listener.file_descriptor().native_handle() },
            index as u64,
        )?;
        self.sources.push(Source::Listener(Box::new(listener)));
        self.listener_inputs = true;
        Ok(InputId(index as u8))
    }

    /// Ends the previous step (recording its statistics), then blocks until the next tick,
    /// input or stop. `None` means stop: drop the ports and the stage and return from `main`.
    pub fn wait(&mut self) -> Result<Option<Wake>, Error> {
        self.finish_step()?;
        if self.stopped {
            return Ok(None);
        }
        if !self.started {
            self.start()?;
        }
        loop {
            if self.waker.stop.is_stopped() || signals::termination_requested() {
                self.stopped = true;
                self.health = StageHealth::STOPPING;
                return Ok(None);
            }
            let mut mono = monotonic_ns();
            if mono >= self.next_heartbeat_ns {
                self.publish_heartbeat(mono)?;
                // `spin` stamps its wake-up with `mono`: not with a time from before the
                // heartbeat went out.
                mono = monotonic_ns();
            }
            let wake = if self.lockstep.is_some() {
                self.wait_lockstep(mono)?
            } else if self.config.busy_poll {
                self.spin(mono)?
            } else {
                self.wait_events(mono)?
            };
            if let Some(wake) = wake {
                return Ok(Some(self.begin(wake)));
            }
        }
    }

    /// Waits on the epoll, drains the listeners that fired and returns whether the timer fired
    /// and which listener inputs did.
    fn service_epoll(&mut self, timeout_ms: i32) -> Result<(bool, u64), Error> {
        let mut timer = false;
        let mut lockstep = false;
        let mut inputs = 0u64;
        for event in self.waker.wait(timeout_ms)? {
            let token = event.u64;
            match token {
                TOKEN_TIMER => timer = true,
                TOKEN_LOCKSTEP => lockstep = true,
                TOKEN_STOP | TOKEN_SIGNAL => {}
                i if (i as usize) < MAX_INPUTS => inputs |= 1 << i,
                _ => {}
            }
        }
        // A listener iceoryx2 left marked as notified with its socket empty (see
        // [`drain_listener`]) never fires again: every notifier then skips the datagram. So,
        // at most every RECOVERY_PERIOD_NS, a wake-up drains the listeners that did not fire
        // too: that resets the mark, and what came meanwhile wakes the stage now.
        let now = monotonic_ns();
        let recover = now >= self.next_recovery_ns;
        if recover {
            self.next_recovery_ns = now + RECOVERY_PERIOD_NS;
        }
        for (i, source) in self.sources.iter().enumerate() {
            let fired = inputs & (1 << i) != 0;
            if let Source::Listener(listener) = source
                && (fired || recover)
                && drain_listener(listener)
                    .map_err(|e| Error::iox(&self.stage, None, "drain listener", e))?
                    > 0
            {
                inputs |= 1 << i;
            }
        }
        if (lockstep || recover)
            && let Some(ls) = &self.lockstep
        {
            drain_listener(&ls.listener).map_err(|e| {
                Error::iox(
                    &self.stage,
                    Some(Service::LockstepTick),
                    "drain listener",
                    e,
                )
            })?;
        }
        Ok((timer, inputs))
    }

    fn start(&mut self) -> Result<(), Error> {
        self.started = true;
        self.health = StageHealth::RUNNING;
        if self.config.priority.is_some() {
            let fifo = realtime::apply(None, self.config.priority);
            realtime::settle(&self.config.name, self.config.require_realtime, &fifo)?;
            self.realtime.fifo_priority = fifo.fifo_priority;
            self.realtime.problems.extend(fifo.problems);
        }
        if self.config.lock_memory {
            // After start-up: every port, buffer and histogram exists, so the lock covers
            // what the loop touches (MCL_FUTURE the rest).
            let lock = realtime::lock_memory();
            realtime::settle(&self.config.name, self.config.require_realtime, &lock)?;
            self.realtime.memory_locked = lock.memory_locked;
            self.realtime.problems.extend(lock.problems);
        }
        let now = monotonic_ns();
        if let Some(ls) = &self.lockstep {
            // Tick 0 = ready: every port of this stage exists, so nothing published from
            // tick 1 on can be missed by it.
            ls.answer(0, 0, LogHash::EMPTY.value())?;
        } else {
            self.start_deadlines(now)?;
        }
        self.publish_heartbeat(now)
    }

    fn begin(&mut self, wake: Wake) -> Wake {
        self.steps += 1;
        let complete_by_ns = match wake.tick {
            Some(tick) if self.lockstep.is_none() => Some(self.record_lateness(tick, wake.now_ns)),
            _ => None,
        };
        self.shared.newest_origin_ns.set(0);
        self.step = Some(StepStart {
            // In real time the wake-up's time was read from the monotonic clock just now.
            mono_ns: if self.lockstep.is_none() {
                wake.now_ns
            } else {
                monotonic_ns()
            },
            now_ns: wake.now_ns,
            complete_by_ns,
        });
        wake
    }

    fn finish_step(&mut self) -> Result<(), Error> {
        let Some(step) = self.step.take() else {
            return Ok(());
        };
        let end_ns = monotonic_ns();
        self.hist
            .processing
            .saturating_record(end_ns.saturating_sub(step.mono_ns));
        if step.complete_by_ns.is_some_and(|by| end_ns > by) {
            self.lateness.overran += 1;
        }
        let origin = self.shared.newest_origin_ns.get();
        if origin != 0 {
            self.hist
                .input_age
                .saturating_record(step.now_ns.saturating_sub(origin));
        }
        let out = self.shared.messages_out.get();
        if let Some(ls) = &mut self.lockstep
            && let Some(tick) = ls.current.take()
        {
            ls.answer(
                tick.tick,
                (out - ls.out_at_tick).min(u32::MAX as u64) as u32,
                self.shared.log.get().unwrap_or_default().value(),
            )?;
        }
        Ok(())
    }

    /// The pipeline clock, ns: CLOCK_MONOTONIC in real-time modes, the current tick's simulated
    /// time in lockstep mode.
    pub fn now_ns(&self) -> u64 {
        match &self.lockstep {
            Some(ls) => ls.sim_now_ns,
            None => monotonic_ns(),
        }
    }

    /// Samples lost on this stage's inputs, per service, since start: gaps in the
    /// publishers' `header.seq` between two samples taken (queue overflow, never silent).
    /// A latest-value input (`Keep::Latest`) counts what a newer sample replaced before the
    /// stage read it (a missed cycle); a sampled one counts that in [`Stage::superseded`].
    pub fn dropped(&self) -> Vec<(Service, u64)> {
        self.shared.dropped.borrow().clone()
    }

    /// Samples superseded by design on this stage's [`Keep::Sampled`] inputs, per service,
    /// since start: those a newer sample replaced between two reads at the stage's own rate.
    pub fn superseded(&self) -> Vec<(Service, u64)> {
        self.shared.superseded.borrow().clone()
    }

    /// Reported in every following heartbeat (e.g. the motor driver's watchdog state).
    pub fn set_health(&mut self, health: StageHealth) {
        self.health = health;
    }

    /// Folds `value` into the running hash reported in `LockstepDone::log_hash` (state that
    /// matters for determinism but is not published; every message sent is folded anyway).
    pub fn mix_log_hash(&mut self, value: u64) {
        if let Some(mut h) = self.shared.log.get() {
            h.mix_parts(Service::LockstepDone, &value.to_le_bytes(), &[]);
            self.shared.log.set(Some(h));
        }
    }

    /// The lockstep log hash so far (None in real time).
    pub fn log_hash(&self) -> Option<u64> {
        self.shared.log.get().map(LogHash::value)
    }

    /// A handle that stops this stage's loop from any thread.
    pub fn stop_handle(&self) -> StopHandle {
        self.waker.stop.clone()
    }

    /// The service names of this stage's pipeline.
    pub fn names(&self) -> &ServiceName {
        &self.names
    }

    pub fn config(&self) -> &StageConfig {
        &self.config
    }

    /// Which real-time settings were applied.
    pub fn realtime(&self) -> &RealtimeStatus {
        &self.realtime
    }

    /// What the summary line reports beyond the heartbeat: the histograms, the per-service
    /// hop latencies, steps run, deadlines passed, the period (ns, 0 when not periodic) and
    /// the lateness counts (periodic, real time).
    pub(crate) fn summary_stats(&self) -> (&Histograms, &Shared, u64, u64, u64, Lateness) {
        (
            &self.hist,
            &self.shared,
            self.steps,
            self.tick_index,
            self.period_ns,
            self.lateness,
        )
    }

    /// Deadlines skipped since start (periodic mode): no step started for them before the
    /// next deadline passed. With [`Stage::overruns`], the deadlines missed.
    pub fn deadline_misses(&self) -> u64 {
        self.deadline_misses
    }

    /// Real-time periodic steps that started in their period but completed after it ended
    /// (after the next deadline); lockstep: 0.
    pub fn overruns(&self) -> u64 {
        self.lateness.overran
    }
}

impl Drop for Stage {
    /// Sends a last heartbeat (health STOPPING, final counts) so the supervisor's summary has
    /// the whole run, drops the stage's own ports and node (iceoryx2 removes their resources
    /// once the caller's ports are gone too: drop those first), then, if this was the
    /// pipeline's last live node, releases the namespace ([`crate::release_namespace`]).
    fn drop(&mut self) {
        let _ = self.finish_step();
        self.health = StageHealth::STOPPING;
        let mono = monotonic_ns();
        let _ = self.publish_heartbeat(mono);
        self.lockstep = None;
        self.sources.clear();
        // SAFETY: neither field is used after this point.
        unsafe {
            ManuallyDrop::drop(&mut self.heartbeat);
            ManuallyDrop::drop(&mut self.node);
        }
        let _ = crate::cleanup::release_namespace(&self.config.namespace);
    }
}

/// The inputs (busy-poll and lockstep probes) that hold samples, as bits.
fn probed_inputs(sources: &[Source]) -> u64 {
    let mut inputs = 0u64;
    for (i, source) in sources.iter().enumerate() {
        if let Source::Probe(probe) = source
            && probe.pending()
        {
            inputs |= 1 << i;
        }
    }
    inputs
}

/// Takes a listener's pending notifications, draining again while a drain found any.
///
/// Why more than one `try_wait`: iceoryx2 0.10's event (unix datagram plus a shared
/// "notified" mark) loses a wake-up when a notifier sends and marks the listener notified
/// between the listener clearing that mark and emptying its socket: the drain swallows the
/// datagram, the mark stays set, and every later notifier, seeing it, sends nothing. The
/// listener's fd then never becomes readable again; in lockstep runs that paced every
/// remaining tick by the supervisor's 10 ms timer (a 12 s run took 140-160 s, 3 runs in 200
/// of a sweep). A second drain after one that found events clears the mark such a notifier
/// set; the rare race the second drain itself may meet is caught by the recovery in
/// [`Stage::service_epoll`]. Returns the events taken.
fn drain_listener(
    listener: &Listener<Ipc>,
) -> Result<u64, iceoryx2::port::listener::ListenerWaitError> {
    let mut total = 0;
    for _ in 0..DRAIN_ROUNDS {
        let n = listener.try_wait(|_| {})?;
        total += n;
        if n == 0 {
            break;
        }
    }
    Ok(total)
}
