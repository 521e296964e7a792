//! After start-up, the data path (loan, fill, send, notify, wake, take, heartbeat, statistics)
//! allocates nothing of the runtime's own. iceoryx2 0.10 itself allocates one small
//! reference-counted cell per loaned sample (`ChunkMutSharedState` in `loan_uninit`), which no
//! public API avoids; the test allows exactly that and nothing more. Its own test binary: it
//! installs a counting global allocator.

use myoflow_runtime::{Keep, Schedule, Stage, StageConfig};
use myoflow_schema::{MuscleRef, Service};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::time::Duration;

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: forwards to the system allocator; only counts (per thread, const-initialised
// thread-local, so counting itself never allocates).
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
        // SAFETY: forwarded.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
        // SAFETY: forwarded.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> u64 {
    ALLOCATIONS.with(|a| a.get())
}

#[test]
fn steady_state_loop_does_not_allocate() {
    let ns = format!("rt-noalloc-{}", std::process::id());
    let mut config = StageConfig::new(
        &ns,
        "loop",
        Schedule::Periodic {
            period: Duration::from_micros(200),
        },
    );
    // Heartbeats (and their percentiles) inside the measured window too.
    config.heartbeat_period = Duration::from_millis(2);
    let mut stage = Stage::new(config).unwrap();
    let out = stage.publisher::<MuscleRef>(Service::MuscleRef).unwrap();
    let mut latest = stage
        .subscriber::<MuscleRef>(Service::MuscleRef, Keep::Latest)
        .unwrap();
    let all = stage
        .subscriber::<MuscleRef>(Service::MuscleRef, Keep::All(16))
        .unwrap();
    let input = stage.wake_on(&all).unwrap();

    let mut step = |stage: &mut Stage, i: u64| {
        let wake = stage.wait().unwrap().unwrap();
        if wake.tick.is_some() {
            let mut r = out.loan().unwrap();
            r.cycle = i;
            r.header.trace.origin_capture_ns = wake.now_ns;
            r.send().unwrap();
        }
        if wake.inputs.contains(input) {
            while let Some(r) = all.take().unwrap() {
                assert!(r.cycle <= i);
            }
        }
        latest.refresh().unwrap();
    };
    for i in 0..200 {
        step(&mut stage, i);
    }
    let before = allocations();
    let beats_before = stage.stats().header.seq;
    let out_before = stage.stats().messages_out;
    for i in 200..1200 {
        step(&mut stage, i);
    }
    let allocated = allocations() - before;
    let stats = stage.stats();
    assert!(
        stats.header.seq > beats_before,
        "heartbeats were sent in the window"
    );
    assert!(stats.messages_out >= 100);
    let loans = (stats.messages_out - out_before) + (stats.header.seq - beats_before);
    assert!(
        allocated <= loans,
        "{allocated} allocations in 1000 steady-state steps with {loans} loans"
    );
}
