//! What the command-line tests share: running `myoflow-bench` and reading its `--json`.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A scratch output folder for one test of this process.
pub fn scratch(tag: &str) -> PathBuf {
    std::env::temp_dir().join(format!("myoflow-bench-{tag}-{}", std::process::id()))
}

/// Runs `myoflow-bench ARGS --json --out OUT` from the repository root (where the shipped
/// pipeline files are); fails the test unless it succeeds and prints one JSON document.
/// Returns the report and stderr (for the assertions' messages).
pub fn bench_json(args: &[&str], out: &Path) -> (Value, String) {
    let run = Command::new(env!("CARGO_BIN_EXE_myoflow-bench"))
        .current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join(".."))
        .args(args)
        .args(["--json", "--out"])
        .arg(out)
        .output()
        .expect("running myoflow-bench");
    let stderr = String::from_utf8_lossy(&run.stderr).into_owned();
    assert!(
        run.status.success(),
        "myoflow-bench {} failed:\n{stderr}",
        args.join(" ")
    );
    let report = serde_json::from_slice(&run.stdout).expect("--json prints one JSON document");
    (report, stderr)
}
