#!/usr/bin/env bash
# The main job on the bundled default: set-up, build, reconstruct the bundled cylinder grasp
# into out/ (reference motion, plot, BVH and report), then evaluate the bundled policy on a
# sphere (Sim, eta and the hold test per episode).
# Usage: scripts/demo.sh [extra reconstruct options]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
scripts/setup.sh
cargo build --release --locked -p vg-cli
mkdir -p out
target/release/vgrasp reconstruct assets/motions/cylinder.keypoints.json \
    -o out/reference.json --plot out/reference.png --export-bvh out/reference.bvh \
    --report out/report.json "$@"
target/release/vgrasp eval --object sphere --lambda 0.75 --episodes 3
