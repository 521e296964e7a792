//! The in-process stand-in for a subscriber queue: what the stage runtime's lockstep
//! subscriber does over iceoryx2 (bounded queue, oldest dropped when full, samples of the
//! current tick or later held back, latest-value slot), on plain values in one thread.

use myoflow_runtime::Message;
use std::collections::VecDeque;

/// A message as the bus carries it: the value and the tick stamped in its header.
pub trait Stamped {
    fn tick(&self) -> u64;
}

impl<T: Message> Stamped for T {
    fn tick(&self) -> u64 {
        self.header().map_or(0, |h| h.tick)
    }
}

/// A slice message: its user header and payload.
#[derive(Debug, Clone)]
pub struct Slice<E, H> {
    pub header: H,
    pub payload: Vec<E>,
}

impl<E, H: Message> Stamped for Slice<E, H> {
    fn tick(&self) -> u64 {
        self.header.header().map_or(0, |h| h.tick)
    }
}

/// One subscriber's queue.
pub struct Inbox<T> {
    queue: VecDeque<T>,
    depth: usize,
    held: Option<T>,
}

impl<T: Stamped + Clone> Inbox<T> {
    /// `depth` as the runtime's lockstep subscriber gets it (at least two).
    pub fn new(depth: usize) -> Self {
        Self {
            queue: VecDeque::with_capacity(depth),
            depth: depth.max(1),
            held: None,
        }
    }

    /// Delivery: a full queue drops its oldest sample (iceoryx2's safe overflow).
    pub fn push(&mut self, v: T) {
        if self.queue.len() == self.depth {
            self.queue.pop_front();
        }
        self.queue.push_back(v);
    }

    /// The oldest sample from before `tick`.
    pub fn take(&mut self, tick: u64) -> Option<T> {
        if self.queue.front().is_some_and(|v| v.tick() < tick) {
            self.queue.pop_front()
        } else {
            None
        }
    }

    /// The newest sample from before `tick`, dropping the older ones.
    pub fn take_latest(&mut self, tick: u64) -> Option<T> {
        let mut newest = None;
        while let Some(v) = self.take(tick) {
            newest = Some(v);
        }
        newest
    }

    /// Moves the newest sample from before `tick` into [`Inbox::last`].
    pub fn refresh(&mut self, tick: u64) -> bool {
        match self.take_latest(tick) {
            Some(v) => {
                self.held = Some(v);
                true
            }
            None => false,
        }
    }

    pub fn last(&self) -> Option<&T> {
        self.held.as_ref()
    }

    /// Samples from before `tick` are queued.
    pub fn pending(&self, tick: u64) -> bool {
        self.queue.front().is_some_and(|v| v.tick() < tick)
    }
}
