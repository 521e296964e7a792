//! One quality-of-service table for every service of the pipeline.
//!
//! iceoryx2 fixes a service's limits when the first process creates it and treats the
//! limits of every later opener as minimum requirements, so all stages must ask for the same
//! numbers: they live here, not in the stages.
//!
//! Slow subscribers: every service has iceoryx2's *safe overflow* enabled. A publisher never
//! blocks and never fails because a subscriber is behind; instead the subscriber's queue drops
//! its oldest sample for the newest. A real-time loop therefore cannot be stalled by a slow
//! consumer, and a consumer that falls behind sees the newest data plus a gap in the
//! publisher's `header.seq`. Consumers that must see every sample (the modifier recording a
//! motion) ask for a deep queue with [`Keep::All`]. A consumer that reads a fast stream at
//! its own slower rate on purpose (the camera rendering at 30 Hz from 1 kHz world states)
//! asks for [`Keep::Sampled`], so that what it passes over by design is not counted as a loss.

use myoflow_schema::Service;

/// How much of a stream a subscriber keeps between two reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Keep {
    /// Only the newest sample (queue depth 1): latest-value semantics for control streams
    /// read at the producer's rate. A sample a newer one replaced before the stage read it
    /// is a missed cycle: counted in [`crate::Stage::dropped`].
    Latest,
    /// Only the newest sample, read at the consumer's own, slower rate on purpose: the
    /// samples a newer one replaced between two reads are superseded by design and counted in
    /// [`crate::Stage::superseded`], not as losses.
    Sampled,
    /// Up to `n` samples, oldest dropped first when full (capped at the service's maximum).
    All(usize),
}

/// iceoryx2 limits of one service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    pub max_publishers: usize,
    pub max_subscribers: usize,
    /// Deepest subscriber queue any subscriber may ask for.
    pub max_buffer: usize,
    /// Samples a subscriber may hold at once (e.g. the last value plus the one being read).
    pub max_borrowed: usize,
    /// Samples replayed to a subscriber that connects late.
    pub history: usize,
}

impl Qos {
    /// The limits of `service`.
    pub const fn of(service: Service) -> Qos {
        match service {
            // 3 MB per sample: keep few. Subscribers: triangulation, the supervisor's monitor
            // and its recorder. Publisher memory = subscribers * (buffer + borrowed) + history
            // + loans = 3 * (2 + 3) + 0 + 2 = 17 frames = 53 MB. Borrowed 3: the newest, the
            // one being replaced, and one a lockstep stage holds back for its next tick.
            Service::StereoFrame => Qos {
                max_publishers: 1,
                max_subscribers: 3,
                max_buffer: 2,
                max_borrowed: 3,
                history: 0,
            },
            // Rare, large, must not be missed by a late converter: history 1.
            Service::Corrections => Qos {
                max_publishers: 1,
                max_subscribers: 3,
                max_buffer: 4,
                max_borrowed: 2,
                history: 1,
            },
            // Edges, not levels: a late subscriber must not see an old STARTED/ENDED.
            Service::MotionEvent => Qos {
                max_publishers: 2,
                max_subscribers: 8,
                max_buffer: 64,
                max_borrowed: 4,
                history: 0,
            },
            Service::Heartbeat => Qos {
                max_publishers: 32,
                max_subscribers: 4,
                max_buffer: 256,
                max_borrowed: 4,
                history: 1,
            },
            // Lockstep ticks must never be replayed; every stage listens.
            Service::LockstepTick => Qos {
                max_publishers: 1,
                max_subscribers: 32,
                max_buffer: 8,
                max_borrowed: 2,
                history: 0,
            },
            Service::LockstepDone => Qos {
                max_publishers: 32,
                max_subscribers: 2,
                max_buffer: 256,
                max_borrowed: 4,
                history: 0,
            },
            // Small control and vision streams (<= 1 kB per sample at <= 1 kHz): deep enough
            // for a recorder to drain 0.25 s of 1 kHz muscle state at once, history 1 so a late
            // subscriber starts from the current value.
            // The modifier must see every state of a trial (Eq. 1 per cycle) even while its
            // end-of-trial work or the vision keep it from reading: up to one second at 1 kHz
            // (modifier::STATE_QUEUE). Publisher memory: 8 * (1024 + 4) + 1 states = 6.6 MB.
            Service::MuscleState => Qos {
                max_publishers: 2,
                max_subscribers: 8,
                max_buffer: 1024,
                max_borrowed: 4,
                history: 1,
            },
            Service::Targets
            | Service::MuscleRef
            | Service::MotorCommand
            | Service::SensorReading
            | Service::WorldState => Qos {
                max_publishers: 2,
                max_subscribers: 8,
                max_buffer: 256,
                max_borrowed: 4,
                history: 1,
            },
        }
    }

    /// The queue depth a lockstep subscriber with `keep` gets: at least two even for
    /// latest-value inputs, so that a producer that already published this tick's sample
    /// cannot push the previous tick's (the one the subscriber may read) out of the queue.
    pub const fn lockstep_buffer_for(&self, keep: Keep) -> usize {
        let depth = self.buffer_for(keep);
        let floor = if self.max_buffer < 2 {
            self.max_buffer
        } else {
            2
        };
        if depth < floor { floor } else { depth }
    }

    /// The queue depth a subscriber with `keep` gets on this service.
    pub const fn buffer_for(&self, keep: Keep) -> usize {
        match keep {
            Keep::Latest | Keep::Sampled => 1,
            Keep::All(n) => {
                if n == 0 {
                    1
                } else if n > self.max_buffer {
                    self.max_buffer
                } else {
                    n
                }
            }
        }
    }
}
