//! When the driver computes Eq. (2): on each new sensor reading, so that the motor boards'
//! sample clock drives the loop and a reading is answered as soon as it arrives, not at the
//! driver's next tick of its own timer (half a period later on average, a whole one at worst).
//! The driver's own 1 kHz timer only watches: a reading that does not come within
//! `timeout_ns` of the last one trips the driver to offset tensions at that deadline.

/// What to do at one wake-up of the driver's loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pace {
    /// A new reading: run Eq. (2) on it and send the command.
    Control,
    /// The readings stopped: command the offset tensions (every wake-up until one comes).
    SensorTimeout,
    /// Nothing to do: no reading yet, or the next one is not due.
    Wait,
}

/// The reading watchdog: how long since the last new reading.
#[derive(Debug, Clone, Copy)]
pub struct ReadingWatch {
    timeout_ns: u64,
    last_fresh_ns: Option<u64>,
    tripped: bool,
    timeouts: u64,
}

impl ReadingWatch {
    /// Trips when no new reading came for longer than `timeout_ns` (pipeline clock).
    pub fn new(timeout_ns: u64) -> Self {
        ReadingWatch {
            timeout_ns,
            last_fresh_ns: None,
            tripped: false,
            timeouts: 0,
        }
    }

    /// The action at a wake-up at `now_ns`, `fresh` when a new reading arrived with it.
    /// Before the first reading there is nothing to control and nothing to miss.
    pub fn on_wake(&mut self, now_ns: u64, fresh: bool) -> Pace {
        if fresh {
            self.last_fresh_ns = Some(now_ns);
            self.tripped = false;
            return Pace::Control;
        }
        match self.last_fresh_ns {
            Some(t) if now_ns.saturating_sub(t) > self.timeout_ns => {
                if !self.tripped {
                    self.tripped = true;
                    self.timeouts += 1;
                }
                Pace::SensorTimeout
            }
            _ => Pace::Wait,
        }
    }

    /// How often the readings stopped for longer than the timeout (each gap counts once).
    pub fn timeouts(&self) -> u64 {
        self.timeouts
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn readings_drive_the_loop_and_a_gap_trips_once_at_its_deadline() {
        let ms = 1_000_000;
        let mut w = ReadingWatch::new(5 * ms);
        assert_eq!(w.on_wake(0, false), Pace::Wait, "no reading yet");
        assert_eq!(w.on_wake(ms, true), Pace::Control);
        assert_eq!(
            w.on_wake(ms + 300_000, false),
            Pace::Wait,
            "timer between readings"
        );
        assert_eq!(
            w.on_wake(6 * ms, false),
            Pace::Wait,
            "exactly at the timeout"
        );
        assert_eq!(w.on_wake(6 * ms + 1, false), Pace::SensorTimeout);
        assert_eq!(w.on_wake(7 * ms, false), Pace::SensorTimeout);
        assert_eq!(w.timeouts(), 1);
        assert_eq!(w.on_wake(8 * ms, true), Pace::Control, "readings back");
        assert_eq!(w.on_wake(20 * ms, false), Pace::SensorTimeout);
        assert_eq!(w.timeouts(), 2);
    }
}
