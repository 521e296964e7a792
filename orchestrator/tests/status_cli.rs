//! `myoflow status` against a fake stage started in the test, and against an empty namespace.

use myoflow_runtime::{Schedule, Stage, StageConfig, leftover_files};
use myoflow_schema::{MuscleRef, Service};
use std::process::Command;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc;
use std::time::Duration;

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// A namespace no other test (or test process) uses.
fn unique_ns(tag: &str) -> String {
    format!(
        "st-{tag}-{}-{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    )
}

fn status(ns: &str) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_myoflow"))
        .args(["status", "--namespace", ns, "--once", "--json"])
        .output()
        .expect("run myoflow status")
}

#[test]
fn status_shows_a_running_stage_with_its_pid_and_rate() {
    let ns = unique_ns("live");
    let (tx, rx) = mpsc::channel();
    let stage_ns = ns.clone();
    // A 200 Hz stage publishing one MuscleRef per tick.
    let fake = std::thread::spawn(move || {
        let mut stage = Stage::new(StageConfig::new(
            &stage_ns,
            "fake-conv",
            Schedule::Periodic {
                period: Duration::from_millis(5),
            },
        ))
        .expect("stage");
        let refs = stage
            .publisher::<MuscleRef>(Service::MuscleRef)
            .expect("publisher");
        tx.send(stage.stop_handle()).expect("hand out stop handle");
        let mut seq = 0;
        while let Some(wake) = stage.wait().expect("wait") {
            if wake.tick.is_some() {
                seq += 1;
                let mut r = MuscleRef::zeroed();
                r.header.seq = seq;
                refs.publish(&r).expect("publish");
            }
        }
    });
    let stop = rx.recv().expect("stage started");
    // Two heartbeats (100 ms apart) must exist before status can give a rate.
    std::thread::sleep(Duration::from_millis(250));
    let out = status(&ns);
    stop.stop();
    fake.join().expect("fake stage");
    assert!(
        out.status.success(),
        "status failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["namespace"], ns.as_str());
    let stages = v["stages"].as_array().expect("stages");
    let names: Vec<&str> = stages.iter().filter_map(|s| s["stage"].as_str()).collect();
    // The status command's own node is not listed.
    assert_eq!(names, ["fake-conv"], "{v}");
    let s = &stages[0];
    assert_eq!(s["pid"], std::process::id());
    assert_eq!(s["health"], "RUNNING", "{s}");
    assert_eq!(s["node_alive"], true);
    assert_eq!(s["schema_version"], myoflow_schema::SCHEMA_VERSION);
    let rate = s["rate_hz"].as_f64().expect("a rate");
    // 200 Hz nominal; a loaded machine misses deadlines (skipped, not caught up).
    assert!((20.0..=250.0).contains(&rate), "rate {rate} Hz");
    assert!(s["messages_out"].as_u64().unwrap() > 0);
    assert_eq!(s["restarts"], 0);
    assert_eq!(
        leftover_files(&ns).unwrap(),
        Vec::<std::path::PathBuf>::new()
    );
}

#[test]
fn status_of_an_empty_namespace_says_no_pipeline() {
    let ns = unique_ns("empty");
    let out = status(&ns);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no pipeline running in namespace") && err.contains(&ns),
        "{err}"
    );
    assert!(out.stdout.is_empty());
    // Looking leaves nothing behind.
    assert_eq!(
        leftover_files(&ns).unwrap(),
        Vec::<std::path::PathBuf>::new()
    );
}
