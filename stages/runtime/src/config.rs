//! How a stage is configured: from code or from the shared command-line arguments.

use crate::Error;

/// Prefix of the line a stage binary prints for `--check`.
pub const CHECK_PREFIX: &str = "MYOFLOW-CHECK ";
use std::time::Duration;

/// What wakes the stage loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Schedule {
    /// Real time: a tick at absolute deadlines `start + k * period` on CLOCK_MONOTONIC (missed
    /// deadlines are counted, never caught up one by one); attached inputs wake it in between.
    Periodic { period: Duration },
    /// Only attached inputs wake it.
    Event,
}

impl Schedule {
    /// The period, ns (0: event-driven).
    pub fn period_ns(self) -> u64 {
        match self {
            Schedule::Periodic { period } => u64::try_from(period.as_nanos()).unwrap_or(u64::MAX),
            Schedule::Event => 0,
        }
    }
}

/// Which clock drives the schedule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Clock {
    /// CLOCK_MONOTONIC: deadlines in real time, inputs wake the stage when they arrive.
    #[default]
    Realtime,
    /// Simulated time from the supervisor: for every `LockstepTick` k the stage steps if its
    /// schedule is due at the tick's simulated time (a periodic deadline passed, or a
    /// `wake_on` input holds samples published at earlier ticks), then answers `LockstepDone`
    /// k with `stage_index`, so nothing it does depends on thread timing.
    Lockstep { stage_index: u32 },
}

/// Everything the runtime needs to run one stage.
#[derive(Debug, Clone, PartialEq)]
pub struct StageConfig {
    /// Pipeline namespace (see `myoflow_schema::ServiceName`).
    pub namespace: String,
    /// Stage name: names the iceoryx2 node and the heartbeat.
    pub name: String,
    pub schedule: Schedule,
    pub clock: Clock,
    /// How often the supervisor has restarted this stage (reported in its heartbeats).
    pub restarts: u32,
    /// Spin on the wake-up sources instead of sleeping (for a stage pinned to its own core).
    pub busy_poll: bool,
    /// CPU to pin the stage's thread to.
    pub cpu: Option<usize>,
    /// SCHED_FIFO priority (1..=99) for the stage's thread.
    pub priority: Option<i32>,
    /// Lock the process's memory (`mlockall`) when the loop starts.
    pub lock_memory: bool,
    /// A pinning, priority or memory lock that cannot be applied is an error, not a warning.
    pub require_realtime: bool,
    /// Time between two heartbeats.
    pub heartbeat_period: Duration,
}

impl StageConfig {
    /// Defaults: no busy-poll, no pinning, normal scheduling, a heartbeat every 100 ms.
    pub fn new(namespace: &str, name: &str, schedule: Schedule) -> Self {
        StageConfig {
            namespace: namespace.to_owned(),
            name: name.to_owned(),
            schedule,
            clock: Clock::Realtime,
            restarts: 0,
            busy_poll: false,
            cpu: None,
            priority: None,
            lock_memory: false,
            require_realtime: false,
            heartbeat_period: Duration::from_millis(100),
        }
    }
}

/// The command-line arguments every stage binary shares; `#[command(flatten)]` them in.
#[derive(Debug, Clone, clap::Args)]
pub struct StageArgs {
    /// Pipeline namespace: all services live under myoflow/<namespace>/.
    #[arg(long, default_value = "default")]
    pub namespace: String,
    /// Stage name (node and heartbeat name); defaults to the binary's own.
    #[arg(long)]
    pub stage_name: Option<String>,
    /// Period of the real-time loop, µs.
    #[arg(long, conflicts_with_all = ["rate_hz", "event"])]
    pub period_us: Option<u64>,
    /// Rate of the real-time loop, Hz.
    #[arg(long, conflicts_with = "event")]
    pub rate_hz: Option<f64>,
    /// Wake only on input (no periodic deadline), overriding the stage's default.
    #[arg(long)]
    pub event: bool,
    /// Run in lockstep with the supervisor's simulated clock, answering as this stage index
    /// (the schedule then runs on simulated time).
    #[arg(long)]
    pub lockstep_index: Option<u32>,
    /// How often the supervisor has restarted this stage (shown in heartbeats).
    #[arg(long, default_value_t = 0)]
    pub restarts: u32,
    /// Check the arguments and the files they name, print one line
    /// `MYOFLOW-CHECK {"schema_version":N}` and exit 0 without touching shared memory.
    #[arg(long)]
    pub check: bool,
    /// Spin instead of sleeping (pin the stage to its own core with --cpu).
    #[arg(long)]
    pub busy_poll: bool,
    /// CPU to pin the stage to.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// SCHED_FIFO priority 1..=99 (needs CAP_SYS_NICE or an rtprio limit; warns and runs
    /// normally otherwise, unless --require-realtime).
    #[arg(long)]
    pub priority: Option<i32>,
    /// Lock all memory (mlockall) when the loop starts, so no page fault on the loop waits
    /// for the disk (needs CAP_IPC_LOCK or an unlimited RLIMIT_MEMLOCK; warns otherwise,
    /// unless --require-realtime).
    #[arg(long)]
    pub lock_memory: bool,
    /// Fail (and fail --check) when --cpu, --priority or --lock-memory cannot be applied,
    /// instead of warning and running without them: for the robot.
    #[arg(long)]
    pub require_realtime: bool,
    /// Heartbeat period, ms.
    #[arg(long, default_value_t = 100)]
    pub heartbeat_ms: u64,
}

impl StageArgs {
    /// The stage configuration, using `default_name` and `default_schedule` where the command
    /// line says nothing.
    pub fn config(
        &self,
        default_name: &str,
        default_schedule: Schedule,
    ) -> Result<StageConfig, Error> {
        let schedule = if self.event {
            Schedule::Event
        } else if let Some(us) = self.period_us {
            if us == 0 {
                return Err(Error::Config("--period-us must be positive".into()));
            }
            Schedule::Periodic {
                period: Duration::from_micros(us),
            }
        } else if let Some(hz) = self.rate_hz {
            if !(hz.is_finite() && hz > 0.0 && hz <= 1e6) {
                return Err(Error::Config(format!("--rate-hz {hz} must be in (0, 1e6]")));
            }
            Schedule::Periodic {
                period: Duration::from_nanos((1e9 / hz).round() as u64),
            }
        } else {
            default_schedule
        };
        if let Some(p) = self.priority
            && !(1..=99).contains(&p)
        {
            return Err(Error::Config(format!(
                "--priority {p} must be a SCHED_FIFO priority in 1..=99"
            )));
        }
        if self.heartbeat_ms == 0 {
            return Err(Error::Config("--heartbeat-ms must be positive".into()));
        }
        let config = StageConfig {
            namespace: self.namespace.clone(),
            name: self
                .stage_name
                .clone()
                .unwrap_or_else(|| default_name.to_owned()),
            schedule,
            clock: match self.lockstep_index {
                Some(stage_index) => Clock::Lockstep { stage_index },
                None => Clock::Realtime,
            },
            restarts: self.restarts,
            busy_poll: self.busy_poll,
            cpu: self.cpu,
            priority: self.priority,
            lock_memory: self.lock_memory,
            require_realtime: self.require_realtime,
            heartbeat_period: Duration::from_millis(self.heartbeat_ms),
        };
        if self.check && self.require_realtime {
            let problems = crate::realtime::probe(self.cpu, self.priority, self.lock_memory);
            if !problems.is_empty() {
                return Err(Error::Realtime {
                    stage: config.name,
                    problems: problems.join("; "),
                });
            }
        }
        if self.check {
            // Every stage binary loads and validates its files before it asks for its
            // configuration, so reaching this point means they are good.
            println!(
                "{CHECK_PREFIX}{{\"schema_version\":{},\"stage\":{:?}}}",
                myoflow_schema::SCHEMA_VERSION,
                config.name
            );
            std::process::exit(0);
        }
        Ok(config)
    }
}
