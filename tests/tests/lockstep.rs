//! Lockstep: the fake pipeline's result depends on the configuration and the seed only. Two
//! multi-process runs and one in-process run of the same seed publish the same bytes (one
//! `log_hash`); another seed publishes others.

use serde_json::Value;
use std::path::PathBuf;
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The `myoflow` binary of this build: next to the test's own directory (target/<profile>).
fn myoflow() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().and_then(|d| d.parent()).unwrap();
    let bin = dir.join("myoflow");
    assert!(
        bin.is_file(),
        "{} not built: run `cargo build --workspace --bins`",
        bin.display()
    );
    bin
}

/// One lockstep run of the fake pipeline; returns its report.
fn run(tag: &str, seed: u64, extra: &[&str]) -> Value {
    let ns = format!("ls-{}-{tag}", std::process::id());
    let seed = seed.to_string();
    let out = Command::new(myoflow())
        .current_dir(root())
        .args(["run", "config/pipelines/fake.toml", "--duration", "1.5"])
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
    let b = run("b", 7, &[]);
    let inproc = run("in", 7, &["--in-process"]);
    let other = run("other", 8, &["--in-process"]);
    assert_eq!(a["ticks"], 1500, "{a}");
    assert_eq!(log_hash(&a), log_hash(&b), "two multi-process runs");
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
