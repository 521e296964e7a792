//! What every end-to-end test needs: the repository root and the `myoflow` binary of this
//! build.

use std::path::PathBuf;

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The `myoflow` binary of this build: next to the test's own directory (target/<profile>).
pub fn myoflow() -> PathBuf {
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
