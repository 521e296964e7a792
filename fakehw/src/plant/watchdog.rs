//! The motor boards' command watchdog.
//!
//! Real boards stop following a controller that went silent: after `timeout_ns` of
//! simulated time without a new target they hold every muscle at its offset tension, which
//! keeps the wires taut without driving the arm, until the next command arrives.

use super::config::WatchdogConfig;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Watchdog {
    enabled: bool,
    timeout_ns: u64,
    last_command_ns: u64,
    active: bool,
}

impl Watchdog {
    /// A watchdog that counts as fed at `now_ns`.
    pub fn new(config: &WatchdogConfig, now_ns: u64) -> Self {
        Self {
            enabled: config.enabled,
            timeout_ns: config.timeout_ns,
            last_command_ns: now_ns,
            active: false,
        }
    }

    /// A command arrived at `now_ns`.
    pub fn feed(&mut self, now_ns: u64) {
        self.last_command_ns = now_ns;
        self.active = false;
    }

    /// Re-evaluates at `now_ns`; returns whether the boards are relaxing to the offset.
    pub fn check(&mut self, now_ns: u64) -> bool {
        self.active =
            self.enabled && now_ns.saturating_sub(self.last_command_ns) >= self.timeout_ns;
        self.active
    }

    pub fn active(&self) -> bool {
        self.active
    }

    pub fn last_command_ns(&self) -> u64 {
        self.last_command_ns
    }
}
