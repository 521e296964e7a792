#!/usr/bin/env bash
# The main job: installs what is missing, builds myoflow and shows the shipped robot:
# validation summary, an evaluation at a pose, and a MuJoCo export.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo build --release --locked -p myoflow
bin=target/release/myoflow
robot=config/robots/kengoro-right-arm.toml
mkdir -p out
"$bin" model check "$robot"
echo
"$bin" model eval "$robot" --q 0,0,0,0,0,0,0.6,0.5,0.2,1.2,0,0,0
echo
"$bin" model export-mjcf "$robot" -o out/kengoro-right-arm.xml
