//! Measures what the runtime adds: cross-process round trips through `myoflow-ping`
//! (MuscleRef out, MuscleState back, each woken by its event) and the wake-up lateness of a
//! 1 kHz periodic loop. Build the ping binary first (`cargo build [--release] -p
//! myoflow-runtime`), then `cargo run [--release] -p myoflow-runtime --example roundtrip
//! [-- --busy-poll]`.

use hdrhistogram::Histogram;
use myoflow_runtime::{Keep, Schedule, Stage, StageConfig, monotonic_ns};
use myoflow_schema::{MuscleRef, MuscleState, Service};
use std::io::{BufRead, BufReader};
use std::time::Duration;

const ROUND_TRIPS: usize = 5000;
const TICKS: usize = 3000;

fn us(h: &Histogram<u64>, q: f64) -> f64 {
    h.value_at_quantile(q) as f64 / 1000.0
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let busy = std::env::args().any(|a| a == "--busy-poll");
    let ns = format!("roundtrip-{}", std::process::id());
    let ping = std::env::current_exe()?
        .parent()
        .and_then(|p| p.parent())
        .map(|p| p.join("myoflow-ping"))
        .ok_or("no target dir")?;
    let mut cmd = std::process::Command::new(&ping);
    cmd.args(["--namespace", &ns, "--stage-name", "pong"]);
    if busy {
        cmd.arg("--busy-poll");
    }
    let mut child = cmd.stdout(std::process::Stdio::piped()).spawn()?;
    let mut child_out = BufReader::new(child.stdout.take().ok_or("stdout")?);
    let mut line = String::new();
    child_out.read_line(&mut line)?;

    let mut config = StageConfig::new(&ns, "ping", Schedule::Event);
    config.busy_poll = busy;
    let mut stage = Stage::new(config)?;
    let refs = stage.publisher::<MuscleRef>(Service::MuscleRef)?;
    let states = stage.subscriber::<MuscleState>(Service::MuscleState, Keep::All(16))?;
    stage.wake_on(&states)?;
    let mut rtt = Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3)?;
    let mut cycle = 0u64;
    while (rtt.len() as usize) < ROUND_TRIPS {
        let sent = monotonic_ns();
        let mut r = refs.loan()?;
        r.cycle = cycle;
        r.header.trace.origin_capture_ns = sent;
        r.send()?;
        'echo: while let Some(_wake) = stage.wait()? {
            while let Some(s) = states.take()? {
                if s.cycle == cycle {
                    rtt.saturating_record(monotonic_ns() - sent);
                    break 'echo;
                }
            }
        }
        cycle += 1;
    }
    // SAFETY: plain kill(2) on our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    child.wait()?;
    drop(states);
    drop(refs);
    drop(stage);

    let mut config = StageConfig::new(
        &ns,
        "clock",
        Schedule::Periodic {
            period: Duration::from_millis(1),
        },
    );
    config.busy_poll = busy;
    let mut clock = Stage::new(config)?;
    let mut late = Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3)?;
    let mut ticks = 0;
    while let Some(wake) = clock.wait()? {
        if let Some(t) = wake.tick {
            late.saturating_record(wake.now_ns.saturating_sub(t.deadline_ns));
            ticks += 1;
            if ticks == TICKS {
                break;
            }
        }
    }
    println!(
        "mode: {}",
        if busy {
            "busy-poll"
        } else {
            "blocking (epoll)"
        }
    );
    println!(
        "cross-process round trip (2 hops, {ROUND_TRIPS}x): p50 {:.1} us, p99 {:.1} us, max {:.1} us",
        us(&rtt, 0.5),
        us(&rtt, 0.99),
        rtt.max() as f64 / 1000.0
    );
    println!(
        "1 kHz tick lateness ({TICKS} ticks): p50 {:.1} us, p99 {:.1} us, max {:.1} us, missed {}",
        us(&late, 0.5),
        us(&late, 0.99),
        late.max() as f64 / 1000.0,
        clock.deadline_misses()
    );
    Ok(())
}
