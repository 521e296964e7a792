//! The one stage loop every myoflow stage process runs.
//!
//! A stage builds a [`Stage`] from its [`StageConfig`] (usually from the shared [`StageArgs`]
//! flattened into its clap command line), creates its ports from it, registers the inputs that
//! should wake it, and loops on [`Stage::wait`] until it returns `None` (SIGINT, SIGTERM or a
//! [`StopHandle`]); dropping the ports and the stage then removes every iceoryx2 resource.
//!
//! * One iceoryx2 node per stage, `myoflow/<namespace>/<stage>`, with all iceoryx2 files of the
//!   pipeline prefixed by namespace ([`iceoryx_config`]), so pipelines never see each other.
//! * Zero copy: publishers loan a zeroed sample in shared memory and hand out `&mut T` (or the
//!   header and `&mut [E]` of a slice); subscribers read samples in place. After start-up the
//!   data path allocates nothing, takes no lock and copies nothing.
//! * Wake-ups: iceoryx2 event listeners, an absolute periodic timerfd and a stop eventfd in one
//!   epoll (see `waker.rs` for why not iceoryx2's `WaitSet`). Busy-poll creates no listeners
//!   and no timerfd: it spins on the subscribers' queues and the clock (shared memory and
//!   vDSO only) and polls the epoll every 1024 spins, so the data path makes no syscall.
//! * Heartbeat every 100 ms on `Service::Heartbeat` with messages in/out, deadline misses and
//!   p50/p99/max of step processing time and input age.
//!
//! ```no_run
//! use myoflow_runtime::{Keep, Schedule, Stage, StageConfig};
//! use myoflow_schema::{MotorCommand, MuscleRef, SensorReading, Service};
//! use std::time::Duration;
//!
//! fn main() -> Result<(), myoflow_runtime::Error> {
//!     let config = StageConfig::new("demo", "motor-driver", Schedule::Periodic {
//!         period: Duration::from_millis(1),
//!     });
//!     let mut stage = Stage::new(config)?;
//!     let mut refs = stage.subscriber::<MuscleRef>(Service::MuscleRef, Keep::Latest)?;
//!     let mut sensors = stage.subscriber::<SensorReading>(Service::SensorReading, Keep::Latest)?;
//!     let commands = stage.publisher::<MotorCommand>(Service::MotorCommand)?;
//!     while let Some(wake) = stage.wait()? {
//!         let Some(tick) = wake.tick else { continue };
//!         refs.refresh()?;
//!         sensors.refresh()?;
//!         let (Some(r), Some(s)) = (refs.last(), sensors.last()) else { continue };
//!         let mut cmd = commands.loan()?;
//!         cmd.header.tick = tick.index;
//!         cmd.header.trace = s.header.trace;
//!         cmd.count = r.count;
//!         cmd.send()?;
//!     }
//!     Ok(())
//! }
//! ```

mod cleanup;
mod config;
mod error;
mod guard;
pub mod inprocess;
mod log_hash;
mod ports;
mod qos;
mod realtime;
mod services;
mod signals;
mod stage;
mod stats;
mod summary;
pub mod task;
mod throttle;
mod waker;
mod wire;

pub use cleanup::{
    CleanupReport, NodeInfo, Release, cleanup_dead_nodes, leftover_files, list_nodes,
    list_services, release_namespace,
};
pub use config::{CHECK_PREFIX, Clock, Schedule, StageArgs, StageConfig};
pub use error::Error;
pub use guard::{ExitCause, run_guarded};
pub use log_hash::{LogHash, bytes_of, slice_bytes};
pub use ports::{
    Input, Loan, PendingProbe, Publisher, Received, ReceivedSlice, SliceLoan, SliceLoanUninit,
    SlicePublisher, SliceSubscriber, Subscriber,
};
pub use qos::{Keep, Qos};
pub use realtime::RealtimeStatus;
pub use services::{file_prefix, iceoryx_config};
pub use signals::{last_signal, termination_requested};
pub use stage::{InputId, Inputs, MAX_INPUTS, Stage, Tick, Wake, sim_deadline};
pub use summary::{SUMMARY_PREFIX, print_summary};
pub use task::io::{
    Ports, Reader, Sendable, SliceLoanMut, SliceReader, SliceView, SliceWriter, StagePorts,
    Trigger, UninitSliceLoan, Writer,
};
pub use task::{Ctx, Flow, Host, StageDef, Task, TaskError, is_lockstep, run_stage};
pub use throttle::ErrorThrottle;
pub use waker::{StopHandle, monotonic_ns};
pub use wire::{Element, Message, UserHeader, zeroed};
