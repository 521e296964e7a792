//! Lockstep: the fake pipeline's result depends on the configuration and the seed only. Two
//! multi-process runs and one in-process run of the same seed publish the same bytes (one
//! `log_hash`); another seed publishes others.

use serde_json::Value;
use std::path::PathBuf;
use std::process::Command;

mod support;
use support::{myoflow, root};

/// The shipped fake pipeline with every stage pinned to CPU 1 and the motor driver at
/// SCHED_FIFO priority 20, in a scratch file.
fn pinned_pipeline() -> PathBuf {
    let text = std::fs::read_to_string(root().join("config/pipelines/fake.toml")).unwrap();
    let mut pinned = String::new();
    for (i, part) in text.split("[[stage]]").enumerate() {
        if i > 0 {
            pinned.push_str("[[stage]]\ncpu = 1\n");
            if part.contains("myoflow-motor-driver") {
                pinned.push_str("priority = 20\n");
            }
        }
        pinned.push_str(part);
    }
    let path = std::env::temp_dir().join(format!("myoflow-pinned-{}.toml", std::process::id()));
    std::fs::write(&path, pinned).unwrap();
    path
}

/// One lockstep run of the fake pipeline, 1.5 s of simulated time; returns its report.
fn run(tag: &str, seed: u64, extra: &[&str]) -> Value {
    run_file(
        "config/pipelines/fake.toml",
        tag,
        seed,
        &[&["--duration", "1.5"], extra].concat(),
    )
}

fn run_file(pipeline: &str, tag: &str, seed: u64, extra: &[&str]) -> Value {
    let ns = format!("ls-{}-{tag}", std::process::id());
    let seed = seed.to_string();
    let out = Command::new(myoflow())
        .current_dir(root())
        .args(["run", pipeline])
        .args(["--seed", &seed, "--json", "--namespace", &ns])
        .args(extra)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "myoflow run ({tag}) failed: {}\n{}",
        String::from_utf8_lossy(&out.stderr),
        String::from_utf8_lossy(&out.stdout)
    );
    let r: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["clock"], "lockstep", "{r}");
    assert!(
        r["leftover_shm_files"]
            .as_array()
            .is_none_or(|a| a.is_empty()),
        "{r}"
    );
    r
}

fn log_hash(r: &Value) -> &str {
    r["log_hash"].as_str().expect("log_hash in the report")
}

#[test]
fn same_seed_same_log_hash_in_processes_and_in_one_thread() {
    let a = run("a", 7, &[]);
    // The second run pinned to another core, one stage at a real-time priority.
    let pinned = pinned_pipeline();
    let b = run_file(pinned.to_str().unwrap(), "b", 7, &["--duration", "1.5"]);
    std::fs::remove_file(&pinned).ok();
    let inproc = run("in", 7, &["--in-process"]);
    let other = run("other", 8, &["--in-process"]);
    assert_eq!(a["ticks"], 1500, "{a}");
    assert_eq!(
        log_hash(&a),
        log_hash(&b),
        "two multi-process runs, one pinned"
    );
    assert_eq!(
        log_hash(&a),
        log_hash(&inproc),
        "multi-process vs in-process"
    );
    assert_ne!(log_hash(&a), log_hash(&other), "another seed");
    // The stages published (the hash is not over an idle pipeline; the modifier publishes at
    // a trial's end only), the same number of messages in both modes.
    let published = |r: &Value| -> Vec<(String, u64)> {
        r["stages"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| {
                (
                    s["name"].as_str().unwrap().to_owned(),
                    s["published"].as_u64().unwrap_or(0),
                )
            })
            .collect()
    };
    assert_eq!(published(&a), published(&inproc));
    for (name, n) in published(&a) {
        assert!(
            n > 0 || name == "modifier",
            "stage {name} published nothing"
        );
    }
}

fn replay(recording: &std::path::Path, from: &str, seed: u64, extra: &[&str]) -> (bool, Value) {
    let out = Command::new(myoflow())
        .current_dir(root())
        .arg("replay")
        .arg(recording)
        .args(["--from", from, "--seed", &seed.to_string(), "--json"])
        .args(extra)
        .output()
        .unwrap();
    let r: Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|_| {
        panic!(
            "replay printed no report: {}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    (out.status.success(), r)
}

/// A recording of a whole trial replayed through the stages from triangulation on
/// reproduces their outputs bit for bit, the modifier's corrections included; so it does
/// with the ground truth moved by 0.25 m (nothing but the fake camera and the plant may read
/// the truth: the agonist correction comes from vision). Replayed from the camera with
/// another seed (other pixel noise) it does not reproduce.
#[test]
fn record_then_replay_reproduces_the_recorded_outputs() {
    let dir = std::env::temp_dir().join(format!("myoflow-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("run.mcap");
    let file_arg = file.to_str().unwrap();
    let r = run_file(
        "config/pipelines/fake.toml",
        "rec",
        5,
        &[
            "--trials",
            "1",
            "--record",
            file_arg,
            "--record-frames",
            "raw",
        ],
    );
    assert!(r["recording"]["frames"].as_u64().unwrap() > 0, "{r}");
    for extra in [&[][..], &["--perturb-truth-m", "0.25"][..]] {
        let (ok, same) = replay(&file, "triangulation", 5, extra);
        assert!(ok, "{extra:?}: {same}");
        assert_eq!(same["identical"], true, "{extra:?}: {same}");
        for service in ["targets", "muscle_ref", "motor_command", "muscle_state"] {
            let s = &same["services"][service];
            assert!(s["equal"].as_u64().unwrap() > 10, "{service}: {s}");
        }
        assert_eq!(same["services"]["corrections"]["equal"], 1, "{same}");
    }
    let (ok, other) = replay(&file, "camera", 6, &[]);
    assert!(!ok, "another seed must not reproduce the frames: {other}");
    assert_eq!(
        other["services"]["stereo_frame"]["identical"], false,
        "{other}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
