//! CPU pinning and SCHED_FIFO for the stage's thread, when configured and permitted.

use std::sync::Once;

static WARNED: Once = Once::new();

/// What was applied; the failures are already reported (once per process).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RealtimeStatus {
    /// The thread is pinned to this CPU.
    pub pinned_cpu: Option<usize>,
    /// The thread runs SCHED_FIFO at this priority.
    pub fifo_priority: Option<i32>,
    /// Why something configured could not be applied (empty if all went well).
    pub problems: Vec<String>,
}

/// Pins the calling thread to `cpu` and gives it SCHED_FIFO `priority`, as far as permitted.
pub fn apply(stage: &str, cpu: Option<usize>, priority: Option<i32>) -> RealtimeStatus {
    let mut status = RealtimeStatus::default();
    if let Some(cpu) = cpu {
        if cpu >= libc::CPU_SETSIZE as usize {
            status
                .problems
                .push(format!("CPU {cpu} is beyond the CPU set size"));
        } else {
            // SAFETY: a zeroed cpu_set_t is the empty set; the calls only read/write it.
            let rc = unsafe {
                let mut set: libc::cpu_set_t = core::mem::zeroed();
                libc::CPU_SET(cpu, &mut set);
                libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set)
            };
            if rc == 0 {
                status.pinned_cpu = Some(cpu);
            } else {
                status.problems.push(format!(
                    "pinning to CPU {cpu} failed ({})",
                    std::io::Error::last_os_error()
                ));
            }
        }
    }
    if let Some(priority) = priority {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: pid 0 = the calling thread; valid param pointer.
        let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if rc == 0 {
            status.fifo_priority = Some(priority);
        } else {
            status.problems.push(format!(
                "SCHED_FIFO priority {priority} not permitted ({}; needs CAP_SYS_NICE or an \
                 rtprio limit)",
                std::io::Error::last_os_error()
            ));
        }
    }
    if !status.problems.is_empty() {
        WARNED.call_once(|| {
            let msg = format!(
                "stage {stage:?}: running without real-time settings: {}",
                status.problems.join("; ")
            );
            if tracing::dispatcher::has_been_set() {
                tracing::warn!("{msg}");
            } else {
                eprintln!("warning: {msg}");
            }
        });
    }
    status
}
