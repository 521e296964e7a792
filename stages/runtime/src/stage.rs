//! The stage: one iceoryx2 node, its ports, and the loop that wakes it.

use crate::config::{Clock, Schedule, StageConfig};
use crate::log_hash::LogHash;
use crate::ports::{
    Gate, Input, PendingProbe, PortCtx, Publisher, SlicePublisher, SliceSubscriber, Subscriber,
};
use crate::qos::{Keep, Qos};
use crate::realtime::{self, RealtimeStatus};
use crate::stats::{Histograms, Lateness, Shared};
use crate::waker::{
    StopHandle, TOKEN_LOCKSTEP, TOKEN_SIGNAL, TOKEN_STOP, TOKEN_TIMER, Waker, monotonic_ns,
};
use crate::wire::{Element, Message, UserHeader};
use crate::{Error, signals};
use iceoryx2::config::Config;
use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::{
    AllocationStrategy, FileDescriptorBased, FileName, IceoryxSend, NodeBuilder, NodeName,
    SemanticString, SignalHandlingMode, ZeroCopySend, ipc,
};
use iceoryx2::service::builder::publish_subscribe::Builder as PubSubBuilder;
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use myoflow_schema::{
    Header, Heartbeat, LockstepDone, LockstepTick, Service, ServiceName, StageHealth, Trace,
};
use std::cell::Cell;
use std::fmt::Debug;
use std::mem::ManuallyDrop;
use std::rc::Rc;
use std::time::Duration;

type Ipc = ipc::Service;

/// Most nodes (processes/stages) that may open one service.
const MAX_NODES: usize = 40;
/// Most listeners and notifiers on one event service.
const MAX_EVENT_PORTS: usize = 40;
/// Most inputs one stage can wake on (bits of [`Inputs`]).
pub const MAX_INPUTS: usize = 64;
/// Busy-poll spins between two epoll_wait(0) calls: enough to keep the syscall off the data
/// path, few enough that the lockstep listener and fallback listeners stay drained (stop and
/// signals are atomic flags, checked on every spin).
const SPINS_PER_EPOLL: u32 = 1024;

/// The iceoryx2 configuration of a pipeline: iceoryx2's defaults, with every file it creates
/// (in /dev/shm and under /tmp/iceoryx2) prefixed `iox2_mf_<namespace>.`. Namespaces cannot
/// contain '.', so no namespace's prefix is a prefix of another's: node lists, dead-node
/// cleanup and leftover checks see exactly one pipeline.
pub fn iceoryx_config(namespace: &str) -> Result<Config, Error> {
    names_of(namespace)?;
    let mut config = Config::default();
    config.global.prefix = FileName::new(file_prefix(namespace).as_bytes()).map_err(|e| {
        Error::Config(format!(
            "namespace {namespace:?} gives no valid iceoryx2 file prefix: {e:?}"
        ))
    })?;
    Ok(config)
}

/// The schema's service names of `namespace`, or why the namespace is invalid.
pub(crate) fn names_of(namespace: &str) -> Result<ServiceName, Error> {
    ServiceName::new(namespace).map_err(|e| Error::Namespace(e.to_string()))
}

/// The file-name prefix of every iceoryx2 file of the pipeline `namespace`.
pub fn file_prefix(namespace: &str) -> String {
    format!("iox2_mf_{namespace}.")
}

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
pub struct Inputs(u64);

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

struct Lockstep {
    stage_index: u32,
    ticks: Subscriber<LockstepTick>,
    done: Publisher<LockstepDone>,
    listener: Listener<Ipc>,
    /// The tick being stepped (answered in `finish_step`).
    current: Option<LockstepTick>,
    out_at_tick: u64,
    sim_now_ns: u64,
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

        let iox_config = iceoryx_config(&config.namespace)?;
        let node_name = NodeName::new(&format!("myoflow/{}/{}", config.namespace, config.name))
            .map_err(|e| Error::iox(&stage, None, "name node", e))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&iox_config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| Error::iox(&stage, None, "create node", e))?;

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
            },
        )?;
        let lockstep = match config.clock {
            Clock::Lockstep { stage_index } => {
                shared.log.set(Some(LogHash::EMPTY));
                let ctx = |service| PortCtx {
                    shared: shared.clone(),
                    stage: stage.clone(),
                    service,
                    counted: false,
                    last_seq: Cell::new(0),
                };
                let ticks = make_subscriber::<LockstepTick>(
                    &node,
                    &names,
                    Service::LockstepTick,
                    Keep::All(Qos::of(Service::LockstepTick).max_buffer),
                    ctx(Service::LockstepTick),
                )?;
                let done = make_publisher::<LockstepDone>(
                    &node,
                    &names,
                    Service::LockstepDone,
                    ctx(Service::LockstepDone),
                )?;
                let listener = event_service(&node, &names, Service::LockstepTick, &stage)?
                    .listener_builder()
                    .create()
                    .map_err(|e| {
                        Error::iox(&stage, Some(Service::LockstepTick), "create listener", e)
                    })?;
                // SAFETY: the fd stays open as long as the listener, which the stage owns.
                waker.add(
                    unsafe { listener.file_descriptor().native_handle() },
                    TOKEN_LOCKSTEP,
                )?;
                Some(Lockstep {
                    stage_index,
                    ticks,
                    done,
                    listener,
                    current: None,
                    out_at_tick: 0,
                    sim_now_ns: 0,
                })
            }
            Clock::Realtime => None,
        };
        Ok(Stage {
            lockstep,
            heartbeat: ManuallyDrop::new(heartbeat),
            sources: Vec::with_capacity(MAX_INPUTS),
            listener_inputs: false,
            spins: 0,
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
        }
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
        let ctx = self.ctx(service);
        let factory = slice_service::<E, H>(&self.node, &self.names, service, &ctx)?;
        let port = factory
            .publisher_builder()
            .initial_max_slice_len(max_len.max(1))
            .allocation_strategy(AllocationStrategy::Static)
            .create()
            .map_err(|e| ctx.err_pub("create slice publisher", e))?;
        let notifier = event_service(&self.node, &self.names, service, &self.stage)?
            .notifier_builder()
            .create()
            .map_err(|e| ctx.err_pub("create notifier", e))?;
        Ok(SlicePublisher {
            port,
            notifier,
            ctx,
            max_len,
        })
    }

    /// A subscriber of a fixed-size message on `service` (counted in messages in).
    pub fn subscriber<T: Message>(
        &self,
        service: Service,
        keep: Keep,
    ) -> Result<Subscriber<T>, Error> {
        self.prepare_hop(service)?;
        make_subscriber(&self.node, &self.names, service, keep, self.ctx(service))
    }

    fn prepare_hop(&self, service: Service) -> Result<(), Error> {
        self.shared.prepare_dropped(service);
        self.shared.prepare_hop(service).map_err(|e| {
            Error::Config(format!(
                "stage {:?}: hop histogram of {service:?}: {e}",
                &*self.stage
            ))
        })
    }

    /// A subscriber of `[E]` slices with user header `H`.
    pub fn slice_subscriber<E: Element, H: Message>(
        &self,
        service: Service,
        keep: Keep,
    ) -> Result<SliceSubscriber<E, H>, Error> {
        self.prepare_hop(service)?;
        let ctx = self.ctx(service);
        let qos = Qos::of(service);
        let factory = slice_service::<E, H>(&self.node, &self.names, service, &ctx)?;
        let port = factory
            .subscriber_builder()
            .buffer_size(buffer_size(&qos, keep, &ctx))
            .create()
            .map_err(|e| ctx.err_pub("create slice subscriber", e))?;
        Ok(SliceSubscriber {
            port: Rc::new(Gate::new(port, ctx.shared.clone())),
            ctx,
        })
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
        let listener = event_service(&self.node, &self.names, service, &self.stage)?
            .listener_builder()
            .create()
            .map_err(|e| Error::iox(&self.stage, Some(service), "create listener", e))?;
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
            if self.lockstep.is_some() {
                if let Some(wake) = self.poll_lockstep()? {
                    return Ok(Some(self.begin(wake)));
                }
                let ns = self.next_heartbeat_ns.saturating_sub(mono);
                let timeout_ms = ns.div_ceil(1_000_000).min(i32::MAX as u64) as i32;
                self.service_epoll(timeout_ms)?;
                continue;
            }
            if self.config.busy_poll {
                if let Some(wake) = self.spin(mono)? {
                    return Ok(Some(self.begin(wake)));
                }
                std::hint::spin_loop();
                continue;
            }
            let ns = self.next_heartbeat_ns.saturating_sub(mono);
            let timeout_ms = ns.div_ceil(1_000_000).min(i32::MAX as u64) as i32;
            let (timer, inputs) = self.service_epoll(timeout_ms)?;
            let mut tick = None;
            if timer {
                let expirations = self.waker.take_expirations();
                if expirations > 0 {
                    tick = Some(self.advance_ticks(expirations));
                }
            }
            if tick.is_some() || inputs != 0 {
                let wake = Wake {
                    now_ns: self.now_ns(),
                    tick,
                    inputs: Inputs(inputs),
                };
                return Ok(Some(self.begin(wake)));
            }
        }
    }

    /// One busy-poll round: the inputs' queues and the deadline from shared memory and the
    /// (vDSO) clock, the epoll only every [`SPINS_PER_EPOLL`] rounds or at a deadline.
    fn spin(&mut self, mono: u64) -> Result<Option<Wake>, Error> {
        let mut inputs = probed_inputs(&self.sources);
        let mut tick = None;
        if self.period_ns > 0 && mono >= self.next_deadline_ns {
            let due = (mono - self.t0_ns) / self.period_ns;
            let expirations = due.saturating_sub(self.tick_index).max(1);
            tick = Some(self.advance_ticks(expirations));
            self.next_deadline_ns = self.t0_ns + (self.tick_index + 1) * self.period_ns;
        }
        self.spins += 1;
        if self.listener_inputs || self.spins >= SPINS_PER_EPOLL || tick.is_some() {
            self.spins = 0;
            let (_, polled) = self.service_epoll(0)?;
            inputs |= polled;
        }
        if tick.is_none() && inputs == 0 {
            return Ok(None);
        }
        // `mono` was read this round: a second clock read would only add its own cost to
        // every hop (busy-poll stages never run in lockstep, so it is the stage's clock).
        Ok(Some(Wake {
            now_ns: mono,
            tick,
            inputs: Inputs(inputs),
        }))
    }

    /// Counts `expirations` deadlines as one tick (the extra ones are misses).
    fn advance_ticks(&mut self, expirations: u64) -> Tick {
        self.tick_index += expirations;
        self.deadline_misses += expirations - 1;
        Tick {
            index: self.tick_index,
            deadline_ns: self.t0_ns + self.tick_index * self.period_ns,
            missed: expirations - 1,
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
        let mut bits = inputs;
        while bits != 0 {
            let i = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            if let Some(Source::Listener(listener)) = self.sources.get(i) {
                listener
                    .try_wait(|_| {})
                    .map_err(|e| Error::iox(&self.stage, None, "drain listener", e))?;
            }
        }
        if lockstep && let Some(ls) = &self.lockstep {
            ls.listener.try_wait(|_| {}).map_err(|e| {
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
            ls.done.publish(&LockstepDone {
                tick: 0,
                stage_index: ls.stage_index,
                published: 0,
                log_hash: LogHash::EMPTY.value(),
            })?;
            return self.publish_heartbeat(now);
        }
        if self.period_ns > 0 {
            self.t0_ns = now;
            self.next_deadline_ns = now + self.period_ns;
            if !self.config.busy_poll {
                let period = Duration::from_nanos(self.period_ns);
                self.waker.start_timer(now + self.period_ns, period)?;
            }
        }
        self.publish_heartbeat(now)
    }

    fn begin(&mut self, wake: Wake) -> Wake {
        self.steps += 1;
        let mut complete_by_ns = None;
        // Against the oldest deadline this wake-up serves: a stall shows its whole length
        // (a missed deadline as lateness past the period), not its remainder.
        if self.lockstep.is_none()
            && let Some(tick) = wake.tick
        {
            let first_due = tick.deadline_ns - tick.missed * self.period_ns;
            let late = wake.now_ns.saturating_sub(first_due);
            self.hist.wake_late.saturating_record(late);
            if 2 * late > self.period_ns {
                self.lateness.late_half += 1;
            }
            complete_by_ns = Some(tick.deadline_ns + self.period_ns);
        }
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
            ls.done.publish(&LockstepDone {
                tick: tick.tick,
                stage_index: ls.stage_index,
                published: (out - ls.out_at_tick).min(u32::MAX as u64) as u32,
                log_hash: self.shared.log.get().unwrap_or_default().value(),
            })?;
        }
        Ok(())
    }

    /// Takes the supervisor's next tick, if one is queued, and decides whether this stage
    /// steps at it: a periodic deadline reached in simulated time, or samples on an input it
    /// wakes on. A tick it does not step at is answered at once.
    fn poll_lockstep(&mut self) -> Result<Option<Wake>, Error> {
        loop {
            let Some(ls) = &mut self.lockstep else {
                return Ok(None);
            };
            let Some(tick) = ls.ticks.take()? else {
                return Ok(None);
            };
            let tick = *tick;
            ls.sim_now_ns = tick.sim_time_ns;
            self.shared.step_tick.set(Some(tick.tick));
            let due = sim_deadline(self.period_ns, &mut self.tick_index, tick.sim_time_ns).map(
                |missed| {
                    self.deadline_misses += missed;
                    Tick {
                        index: tick.tick,
                        deadline_ns: self.tick_index * self.period_ns,
                        missed,
                    }
                },
            );
            let inputs = probed_inputs(&self.sources);
            if due.is_some() || inputs != 0 {
                ls.current = Some(tick);
                ls.out_at_tick = self.shared.messages_out.get();
                return Ok(Some(Wake {
                    now_ns: tick.sim_time_ns,
                    tick: due,
                    inputs: Inputs(inputs),
                }));
            }
            ls.done.publish(&LockstepDone {
                tick: tick.tick,
                stage_index: ls.stage_index,
                published: 0,
                log_hash: self.shared.log.get().unwrap_or_default().value(),
            })?;
        }
    }

    /// Lockstep: the supervisor's tick being stepped (None outside a step or in real time).
    pub fn lockstep_tick(&self) -> Option<u64> {
        self.lockstep
            .as_ref()
            .and_then(|ls| ls.current.map(|t| t.tick))
    }

    fn fill_heartbeat(&self, hb: &mut Heartbeat) {
        *hb = self.template;
        hb.header = Header {
            tick: self.steps,
            seq: self.heartbeat_seq,
            publish_ns: self.now_ns(),
            trace: Trace::ZERO,
        };
        hb.health = self.health;
        hb.messages_in = self.shared.messages_in.get();
        hb.messages_out = self.shared.messages_out.get();
        hb.deadline_misses = self.deadline_misses;
        hb.dropped = self.shared.dropped_total();
        hb.processing_ns = Histograms::summary(&self.hist.processing);
        hb.input_age_ns = Histograms::summary(&self.hist.input_age);
    }

    fn publish_heartbeat(&mut self, mono: u64) -> Result<(), Error> {
        self.heartbeat_seq += 1;
        let period = self.config.heartbeat_period.as_nanos() as u64;
        // Next beat on the original grid, never in the past (no bursts after a stall).
        self.next_heartbeat_ns = if self.next_heartbeat_ns == 0 {
            mono + period
        } else {
            let mut next = self.next_heartbeat_ns + period;
            if next <= mono {
                next = mono + period;
            }
            next
        };
        let mut loan = self.heartbeat.loan()?;
        self.fill_heartbeat(&mut loan);
        loan.send()
    }

    /// The pipeline clock, ns: CLOCK_MONOTONIC in real-time modes, the current tick's simulated
    /// time in lockstep mode.
    pub fn now_ns(&self) -> u64 {
        match &self.lockstep {
            Some(ls) => ls.sim_now_ns,
            None => monotonic_ns(),
        }
    }

    /// The statistics as the next heartbeat would report them.
    pub fn stats(&self) -> Heartbeat {
        let mut hb = self.template;
        self.fill_heartbeat(&mut hb);
        hb
    }

    /// Samples lost on this stage's inputs, per service, since start: gaps in the
    /// publishers' `header.seq` between two samples taken (queue overflow, never silent).
    /// A latest-value input (`Keep::Latest`) loses what a newer sample replaced by design;
    /// the count says how much.
    pub fn dropped(&self) -> Vec<(Service, u64)> {
        self.shared.dropped.borrow().clone()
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
    /// hop latencies, steps run, deadlines passed and the lateness counts (periodic, real
    /// time).
    pub(crate) fn summary_stats(&self) -> (&Histograms, &Shared, u64, u64, Lateness) {
        (
            &self.hist,
            &self.shared,
            self.steps,
            self.tick_index,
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

impl PortCtx {
    pub(crate) fn err_pub(&self, action: &'static str, detail: impl core::fmt::Debug) -> Error {
        Error::iox(&self.stage, Some(self.service), action, detail)
    }
}

fn iox_name(
    names: &ServiceName,
    service: Service,
    stage: &str,
) -> Result<iceoryx2::prelude::ServiceName, Error> {
    iceoryx2::prelude::ServiceName::new(&names.of(service))
        .map_err(|e| Error::iox(stage, Some(service), "name service", e))
}

fn event_service(
    node: &Node<Ipc>,
    names: &ServiceName,
    service: Service,
    stage: &str,
) -> Result<EventFactory<Ipc>, Error> {
    node.service_builder(&iox_name(names, service, stage)?)
        .event()
        .max_listeners(MAX_EVENT_PORTS)
        .max_notifiers(MAX_EVENT_PORTS)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| Error::iox(stage, Some(service), "open or create event service", e))
}

/// The service settings every pub-sub port applies, from the service's QoS: an opener
/// must ask for what the creator configured, so they are written once.
fn with_qos<P: Debug + IceoryxSend + ?Sized, U: Debug + ZeroCopySend>(
    builder: PubSubBuilder<P, U, Ipc>,
    qos: &Qos,
) -> PubSubBuilder<P, U, Ipc> {
    builder
        .enable_safe_overflow(true)
        .history_size(qos.history)
        .subscriber_max_buffer_size(qos.max_buffer)
        .subscriber_max_borrowed_samples(qos.max_borrowed)
        .max_publishers(qos.max_publishers)
        .max_subscribers(qos.max_subscribers)
        .max_nodes(MAX_NODES)
}

/// The service of fixed-size messages `T` on `service`, opened or created with its QoS.
fn fixed_service<T: Message>(
    node: &Node<Ipc>,
    names: &ServiceName,
    service: Service,
    ctx: &PortCtx,
) -> Result<PubSubFactory<Ipc, T, ()>, Error> {
    with_qos(
        node.service_builder(&iox_name(names, service, &ctx.stage)?)
            .publish_subscribe::<T>(),
        &Qos::of(service),
    )
    .open_or_create()
    .map_err(|e| ctx.err_pub("open or create service", e))
}

/// The service of `[E]` slices with user header `H` on `service`, opened or created with
/// its QoS.
fn slice_service<E: Element, H: Message>(
    node: &Node<Ipc>,
    names: &ServiceName,
    service: Service,
    ctx: &PortCtx,
) -> Result<PubSubFactory<Ipc, [E], UserHeader<H>>, Error> {
    with_qos(
        node.service_builder(&iox_name(names, service, &ctx.stage)?)
            .publish_subscribe::<[E]>()
            .user_header::<UserHeader<H>>(),
        &Qos::of(service),
    )
    .open_or_create()
    .map_err(|e| ctx.err_pub("open or create service", e))
}

fn make_publisher<T: Message>(
    node: &Node<Ipc>,
    names: &ServiceName,
    service: Service,
    ctx: PortCtx,
) -> Result<Publisher<T>, Error> {
    let factory = fixed_service::<T>(node, names, service, &ctx)?;
    let port = factory
        .publisher_builder()
        .create()
        .map_err(|e| ctx.err_pub("create publisher", e))?;
    let notifier = event_service(node, names, service, &ctx.stage)?
        .notifier_builder()
        .create()
        .map_err(|e| ctx.err_pub("create notifier", e))?;
    Ok(Publisher {
        port,
        notifier,
        ctx,
    })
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

/// Lockstep's periodic schedule on simulated time, the one rule the runtime and the
/// in-process runner share: with `reached` deadlines (multiples of `period_ns`) counted so
/// far, is one due at `sim_ns`? Returns how many were skipped (0 normally) and counts them
/// all as reached; `None` when none is due or the stage is not periodic (`period_ns` 0).
pub fn sim_deadline(period_ns: u64, reached: &mut u64, sim_ns: u64) -> Option<u64> {
    let now = sim_ns.checked_div(period_ns)?;
    if now <= *reached {
        return None;
    }
    let missed = now - *reached - 1;
    *reached = now;
    Some(missed)
}

/// The subscriber's queue depth (deeper in lockstep, see [`Qos::lockstep_buffer_for`]).
fn buffer_size(qos: &Qos, keep: Keep, ctx: &PortCtx) -> usize {
    if ctx.shared.log.get().is_some() {
        qos.lockstep_buffer_for(keep)
    } else {
        qos.buffer_for(keep)
    }
}

fn make_subscriber<T: Message>(
    node: &Node<Ipc>,
    names: &ServiceName,
    service: Service,
    keep: Keep,
    ctx: PortCtx,
) -> Result<Subscriber<T>, Error> {
    let qos = Qos::of(service);
    let factory = fixed_service::<T>(node, names, service, &ctx)?;
    let port = factory
        .subscriber_builder()
        .buffer_size(buffer_size(&qos, keep, &ctx))
        .create()
        .map_err(|e| ctx.err_pub("create subscriber", e))?;
    Ok(Subscriber {
        port: Rc::new(Gate::new(port, ctx.shared.clone())),
        held: None,
        ctx,
    })
}
