#!/usr/bin/env bash
# The whole test suite: installs what is missing, then runs every test of the workspace.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
# The pipeline tests start the stage binaries, which `cargo test` alone does not always build.
cargo build --workspace --bins --locked
cargo test --workspace --locked "$@"
