#!/usr/bin/env bash
# The whole test suite: installs what is missing, then runs every test of the workspace and
# the style checks (formatting, clippy with warnings as errors); fails on any of them.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
# The pipeline tests start the stage binaries, which `cargo test` alone does not always build.
# Built together with the tests, so that the binaries and the tests share one feature
# resolution (dev-dependencies included) and every crate is compiled once, not twice; in the
# release profile, the one `scripts/demo.sh` builds too, so either command reuses the other's.
cargo build --release --workspace --bins --tests --locked
# The style ratchet, after the build: clippy in the same (release) profile reuses its build
# scripts' outputs (OpenCV's and iceoryx2's bindings are not generated again).
cargo fmt --all --check
cargo clippy --release --workspace --all-targets --locked -- -D warnings
cargo test --release --workspace --locked "$@"
