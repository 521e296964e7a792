//! Lockstep, the deterministic clock: the supervisor publishes `LockstepTick` k (simulated
//! time k ms) once every stage answered tick k-1 with `LockstepDone`, and a stage steps at a
//! tick only when its periodic schedule is due in simulated time or an input it wakes on
//! holds samples. What a stage sees then depends on the tick alone, never on when a
//! notification arrived, so the same files and seed give the same log hash.
//!
//! Apart from the real-time clock (`realtime_clock.rs`) because nothing of it reads the
//! monotonic clock: its deadlines are [`sim_deadline`]'s, on simulated time.

use super::{Inputs, Stage, Tick, Wake, probed_inputs};
use crate::Error;
use crate::log_hash::LogHash;
use crate::ports::{PortCtx, Publisher, Subscriber};
use crate::qos::{Keep, Qos};
use crate::services::{Ipc, make_listener, make_publisher, make_subscriber};
use crate::stats::Shared;
use crate::waker::{TOKEN_LOCKSTEP, Waker};
use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::FileDescriptorBased;
use myoflow_schema::{LockstepDone, LockstepTick, Service, ServiceName};
use std::cell::Cell;
use std::rc::Rc;

/// A lockstep stage's side of the gate: the supervisor's ticks in, its answers out.
pub(super) struct Lockstep {
    stage_index: u32,
    ticks: Subscriber<LockstepTick>,
    done: Publisher<LockstepDone>,
    pub(super) listener: Listener<Ipc>,
    /// The tick being stepped (answered in `finish_step`).
    pub(super) current: Option<LockstepTick>,
    /// Messages out when the current tick's step began (its answer counts what it added).
    pub(super) out_at_tick: u64,
    pub(super) sim_now_ns: u64,
}

impl Lockstep {
    /// Starts the stage's log hash (so that its subscribers are sized for lockstep, see
    /// [`Qos::lockstep_buffer_for`]), opens the tick and answer services and puts the tick
    /// listener into the stage's epoll.
    pub(super) fn open(
        node: &Node<Ipc>,
        names: &ServiceName,
        shared: &Rc<Shared>,
        stage: &Rc<str>,
        waker: &Waker,
        stage_index: u32,
    ) -> Result<Lockstep, Error> {
        shared.log.set(Some(LogHash::EMPTY));
        let ctx = |service| PortCtx {
            shared: shared.clone(),
            stage: stage.clone(),
            service,
            counted: false,
            last_seq: Cell::new(0),
            sampled: false,
        };
        let ticks = make_subscriber::<LockstepTick>(
            node,
            names,
            Service::LockstepTick,
            Keep::All(Qos::of(Service::LockstepTick).max_buffer),
            ctx(Service::LockstepTick),
        )?;
        let done = make_publisher::<LockstepDone>(
            node,
            names,
            Service::LockstepDone,
            ctx(Service::LockstepDone),
        )?;
        let listener = make_listener(node, names, Service::LockstepTick, stage)?;
        // SAFETY: the fd stays open as long as the listener, which the stage owns.
        waker.add(
            unsafe { listener.file_descriptor().native_handle() },
            TOKEN_LOCKSTEP,
        )?;
        Ok(Lockstep {
            stage_index,
            ticks,
            done,
            listener,
            current: None,
            out_at_tick: 0,
            sim_now_ns: 0,
        })
    }

    /// Tells the supervisor this stage is through with `tick` (tick 0: ready, every port
    /// exists), having published `published` messages at it, with its log hash so far.
    pub(super) fn answer(&self, tick: u64, published: u32, log_hash: u64) -> Result<(), Error> {
        self.done.publish(&LockstepDone {
            tick,
            stage_index: self.stage_index,
            published,
            log_hash,
        })
    }
}

impl Stage {
    /// Takes the supervisor's next tick, if one is queued, and decides whether this stage
    /// steps at it: a periodic deadline reached in simulated time, or samples on an input it
    /// wakes on. A tick it does not step at is answered at once.
    pub(super) fn poll_lockstep(&mut self) -> Result<Option<Wake>, Error> {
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
            ls.answer(
                tick.tick,
                0,
                self.shared.log.get().unwrap_or_default().value(),
            )?;
        }
    }

    /// Lockstep's wait: the next tick this stage steps at, else the epoll (the tick listener,
    /// the stop and signal fds) until the next heartbeat is due. `None`: look again.
    pub(super) fn wait_lockstep(&mut self, mono: u64) -> Result<Option<Wake>, Error> {
        if let Some(wake) = self.poll_lockstep()? {
            return Ok(Some(wake));
        }
        self.service_epoll(self.ms_to_heartbeat(mono))?;
        Ok(None)
    }

    /// Lockstep: the supervisor's tick being stepped (None outside a step or in real time).
    pub fn lockstep_tick(&self) -> Option<u64> {
        self.lockstep
            .as_ref()
            .and_then(|ls| ls.current.map(|t| t.tick))
    }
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
