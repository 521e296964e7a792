//! A bare 1 kHz SCHED_FIFO loop (absolute clock_nanosleep, nothing else) run beside the
//! pipeline: what the machine itself allows. On a loaded virtual machine its misses set a floor
//! that no stage can go below, so the pipeline's 1 kHz figures are read against it. It runs
//! from the start of `myoflow run` to its end, recording after a warm-up.

use super::analysis::Percentiles;
use crate::Error;
use hdrhistogram::Histogram;
use serde::Serialize;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;

const PERIOD_NS: u64 = 1_000_000;
/// Not recorded for the first seconds: the pipeline's start-up (the fake hardware settles its
/// plant at its real-time priority on the 1 kHz CPU before its loop starts) is not the
/// steady state the stages' own figures describe.
const WARMUP_NS: u64 = 3_000_000_000;

/// The reference loop's figures.
#[derive(Debug, Clone, Serialize)]
pub struct ReferenceLoop {
    pub cpu: usize,
    /// SCHED_FIFO priority, None where not permitted (then the figures are of normal
    /// scheduling).
    pub fifo_priority: Option<i32>,
    pub deadlines: u64,
    /// Deadlines passed without a wake-up before the next one (the loop does no work, so a
    /// wake-up in its period is a completed step: the stages' `deadline_misses` in the same
    /// sense).
    pub deadline_misses: u64,
    /// Wake-ups more than half a period after their deadline.
    pub late_half_period: u64,
    /// Wake-up minus the oldest deadline due, ns.
    pub wake_late: Percentiles,
}

impl ReferenceLoop {
    pub fn miss_fraction(&self) -> f64 {
        self.deadline_misses as f64 / self.deadlines.max(1) as f64
    }

    /// Wake-ups over half a period late as a fraction of the deadlines.
    pub fn late_half_fraction(&self) -> f64 {
        self.late_half_period as f64 / self.deadlines.max(1) as f64
    }
}

/// The running loop; [`Running::finish`] stops it.
pub struct Running {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<Result<ReferenceLoop, Error>>,
}

fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid pointer; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn sleep_until(ns: u64) {
    let ts = libc::timespec {
        tv_sec: (ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: valid pointer; an interrupted sleep only makes the loop wake early.
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            core::ptr::null_mut(),
        )
    };
}

/// Starts the loop in its own thread on `cpu` at SCHED_FIFO `priority` (where permitted).
pub fn start(cpu: usize, priority: i32) -> Result<Running, Error> {
    let mut late =
        Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 2).map_err(|e| Error::Histogram {
            what: "reference loop lateness".into(),
            detail: e.to_string(),
        })?;
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let thread = std::thread::Builder::new()
        .name("reference-1khz".into())
        .spawn(move || {
            crate::transport::pin_current_thread(cpu)?;
            let param = libc::sched_param {
                sched_priority: priority,
            };
            // SAFETY: pid 0 = this thread; valid param pointer.
            let fifo = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0;
            let (mut deadlines, mut misses, mut late_half) = (0u64, 0u64, 0u64);
            let record_from = now_ns() + WARMUP_NS;
            let mut next = now_ns() + PERIOD_NS;
            while !flag.load(Ordering::Relaxed) {
                sleep_until(next);
                let now = now_ns();
                if now < next {
                    continue;
                }
                let lateness = now - next;
                let expirations = 1 + lateness / PERIOD_NS;
                if next >= record_from {
                    late.saturating_record(lateness);
                    deadlines += expirations;
                    misses += expirations - 1;
                    late_half += u64::from(2 * lateness > PERIOD_NS);
                }
                next += expirations * PERIOD_NS;
            }
            let q = |x: f64| late.value_at_quantile(x);
            Ok(ReferenceLoop {
                cpu,
                fifo_priority: fifo.then_some(priority),
                deadlines,
                deadline_misses: misses,
                late_half_period: late_half,
                wake_late: Percentiles {
                    p50_ns: q(0.5),
                    p99_ns: q(0.99),
                    p999_ns: q(0.999),
                    max_ns: late.max(),
                    count: late.len(),
                },
            })
        })
        .map_err(|e| Error::io("starting the reference loop thread", e))?;
    Ok(Running { stop, thread })
}

impl Running {
    pub fn finish(self) -> Result<ReferenceLoop, Error> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().map_err(|_| Error::Report {
            problem: "the reference loop thread panicked".into(),
        })?
    }
}
