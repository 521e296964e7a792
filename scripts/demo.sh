#!/usr/bin/env bash
# The main job: installs what is missing, builds myoflow and its stages, and runs the paper's
# badminton experiment on the fake hardware end to end (every stage its own process, in
# lockstep): swing 1 planned on the kinematic model alone, swing 2 corrected by the agonist
# modifier from what the cameras saw, swing 3 with the antagonist modifier too. It prints the
# table per swing and where the figures and report.md are.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
# The same build as scripts/test.sh (binaries and tests, one feature resolution), so that the
# test suite afterwards compiles nothing again.
cargo build --release --locked --workspace --bins --tests
target/release/myoflow experiment badminton --seed "${SEED:-1}" --out out/experiment-badminton
