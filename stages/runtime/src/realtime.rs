//! CPU pinning, SCHED_FIFO and locked memory for the stage, when configured and permitted.
//!
//! By default a setting that is not permitted is a warning (a developer's machine runs the
//! pipeline without privileges); with `require` it is an error, so that a robot never runs
//! unpinned, at normal priority or with pageable memory without anyone noticing.

use std::sync::Once;

static WARNED: Once = Once::new();

/// What was applied; the failures are already reported (once per process).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RealtimeStatus {
    /// The thread is pinned to this CPU.
    pub pinned_cpu: Option<usize>,
    /// The thread runs SCHED_FIFO at this priority.
    pub fifo_priority: Option<i32>,
    /// The process's memory is locked (`mlockall`, current and future mappings).
    pub memory_locked: bool,
    /// Why something configured could not be applied (empty if all went well).
    pub problems: Vec<String>,
}

/// Pins the calling thread to `cpu` and gives it SCHED_FIFO `priority`, as far as permitted;
/// what was not is in the status's problems, for [`settle`].
pub fn apply(cpu: Option<usize>, priority: Option<i32>) -> RealtimeStatus {
    let mut status = RealtimeStatus::default();
    if let Some(cpu) = cpu {
        match pin(cpu) {
            Ok(()) => status.pinned_cpu = Some(cpu),
            Err(p) => status.problems.push(p),
        }
    }
    if let Some(priority) = priority {
        match fifo(priority) {
            Ok(()) => status.fifo_priority = Some(priority),
            Err(p) => status.problems.push(p),
        }
    }
    status
}

/// Locks the process's current and future mappings into RAM, so that no page fault on the
/// 1 kHz path waits for the disk. Done only where the lock limit cannot make a later
/// allocation fail: with `MCL_FUTURE` under a finite `RLIMIT_MEMLOCK` (8 MiB by default), the
/// first iceoryx2 segment past the limit would fail to map instead of the lock failing now.
pub fn lock_memory() -> RealtimeStatus {
    let mut status = RealtimeStatus::default();
    match memlock_limit_problem() {
        Some(problem) => status.problems.push(problem),
        None => {
            // SAFETY: mlockall takes flags only.
            let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
            if rc == 0 {
                status.memory_locked = true;
            } else {
                status.problems.push(format!(
                    "locking memory failed ({}; needs CAP_IPC_LOCK or LimitMEMLOCK=infinity)",
                    std::io::Error::last_os_error()
                ));
            }
        }
    }
    status
}

/// Why locking all memory is not safe here, if it is not: a finite lock limit without the
/// privilege to exceed it.
fn memlock_limit_problem() -> Option<String> {
    let mut limit = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: valid pointer to an rlimit.
    let rc = unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut limit) };
    if rc != 0 || has_ipc_lock() || limit.rlim_cur == libc::RLIM_INFINITY {
        return None;
    }
    Some(format!(
        "locking memory not permitted (RLIMIT_MEMLOCK is {} bytes; needs CAP_IPC_LOCK or \
         LimitMEMLOCK=infinity)",
        limit.rlim_cur
    ))
}

/// Whether `cpu`, `priority` and memory locking could be applied, tried on a scratch
/// thread (and memory unlocked again) so that the caller stays as it was: the `--check` of
/// a stage that must run real-time, so that the supervisor refuses the pipeline before
/// anything starts rather than a stage failing at its first deadline.
pub fn probe(cpu: Option<usize>, priority: Option<i32>, lock: bool) -> Vec<String> {
    let mut problems = std::thread::scope(|s| {
        s.spawn(|| {
            let mut problems = Vec::new();
            if let Some(cpu) = cpu {
                problems.extend(pin(cpu).err());
            }
            if let Some(priority) = priority {
                problems.extend(fifo(priority).err());
            }
            problems
        })
        .join()
        .unwrap_or_else(|_| vec!["the real-time probe thread panicked".to_owned()])
    });
    if lock {
        match memlock_limit_problem() {
            Some(p) => problems.push(p),
            None => {
                // SAFETY: flags only; undone at once (this is a check, not the stage).
                if unsafe { libc::mlockall(libc::MCL_CURRENT) } != 0 {
                    problems.push(format!(
                        "locking memory failed ({})",
                        std::io::Error::last_os_error()
                    ));
                } else {
                    // SAFETY: no preconditions.
                    unsafe { libc::munlockall() };
                }
            }
        }
    }
    problems
}

/// Whether the process may lock memory past its limit: CAP_IPC_LOCK in its effective set
/// (root has it unless a service manager or `setpriv` took it away, so uid 0 is not enough).
fn has_ipc_lock() -> bool {
    const CAP_IPC_LOCK: u32 = 14;
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("CapEff:"))
                .and_then(|hex| u64::from_str_radix(hex.trim(), 16).ok())
        })
        .is_some_and(|caps| caps & (1 << CAP_IPC_LOCK) != 0)
}

fn pin(cpu: usize) -> Result<(), String> {
    if cpu >= libc::CPU_SETSIZE as usize {
        return Err(format!("CPU {cpu} is beyond the CPU set size"));
    }
    // SAFETY: a zeroed cpu_set_t is the empty set; the calls only read/write it.
    let rc = unsafe {
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(format!(
            "pinning to CPU {cpu} failed ({})",
            std::io::Error::last_os_error()
        ))
    }
}

fn fifo(priority: i32) -> Result<(), String> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: pid 0 = the calling thread; valid param pointer.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(format!(
            "SCHED_FIFO priority {priority} not permitted ({}; needs CAP_SYS_NICE or an \
             rtprio limit)",
            std::io::Error::last_os_error()
        ))
    }
}

/// What the stage does with settings that could not be applied: an error when they are
/// required, else one warning per process.
pub fn settle(stage: &str, require: bool, status: &RealtimeStatus) -> Result<(), crate::Error> {
    if status.problems.is_empty() {
        return Ok(());
    }
    if require {
        return Err(crate::Error::Realtime {
            stage: stage.to_owned(),
            problems: status.problems.join("; "),
        });
    }
    {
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
    Ok(())
}
