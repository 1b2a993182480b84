#!/usr/bin/env bash
# The main job on the bundled default: set-up, build, then reconstruct the bundled cylinder
# grasp into out/ (reference motion, plot, BVH and report).
# Usage: scripts/demo.sh [extra reconstruct options]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
scripts/setup.sh
cargo build --release --locked -p vg-cli
mkdir -p out
exec target/release/vgrasp reconstruct assets/motions/cylinder.keypoints.json \
    -o out/reference.json --plot out/reference.png --export-bvh out/reference.bvh \
    --report out/report.json "$@"
