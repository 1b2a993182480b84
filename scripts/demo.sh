#!/usr/bin/env bash
# The main job on the bundled defaults: set-up, build, then `vgrasp demo`: reconstruct the
# bundled sphere grasp, evaluate the bundled policy on sphere, cube and cylinder, render a PNG
# and a GIF of the grasp and record it for Foxglove, all into out/.
# Usage: scripts/demo.sh [vgrasp demo options, e.g. --out DIR --episodes N]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
scripts/setup.sh
cargo build --release --locked -p vg-cli
target/release/vgrasp demo "$@"
