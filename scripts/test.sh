#!/usr/bin/env bash
# The whole test suite: installs what is missing, then runs every test of the workspace.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
# The pipeline tests start the stage binaries, which `cargo test` alone does not always build.
# Built together with the tests, so that the binaries and the tests share one feature
# resolution (dev-dependencies included) and every crate is compiled once, not twice; in the
# release profile, the one `scripts/demo.sh` builds too, so either command reuses the other's.
cargo build --release --workspace --bins --tests --locked
cargo test --release --workspace --locked "$@"
