#!/usr/bin/env bash
# Every check CI runs: set-up, formatting, clippy, docs and all the tests.
# Usage: scripts/test.sh
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
scripts/setup.sh
export VGRASP_PYTHON="$root/.venv/bin/python"
echo "[test] cargo fmt --check" >&2
cargo fmt --all --check
echo "[test] cargo clippy" >&2
cargo clippy --workspace --all-targets --locked -- -D warnings
echo "[test] vg-viz's features: MCAP alone compiles no wgpu" >&2
if cargo tree -p vg-viz --no-default-features --features mcap -e normal --locked | grep -q "wgpu"; then
    echo "vg-viz --features mcap pulls in wgpu" >&2
    exit 1
fi
echo "[test] vendor/rapier3d: the crates.io release plus its patches; its multibody tests" >&2
scripts/check-vendor.sh
CARGO_TARGET_DIR="$root/target/rapier3d" cargo test --manifest-path vendor/rapier3d/Cargo.toml --tests --locked
echo "[test] cargo doc" >&2
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --locked
echo "[test] cargo test" >&2
cargo test --workspace --locked
echo "[test] python tests (the vgrasp package)" >&2
"$root/.venv/bin/python" -m pytest -q -p no:cacheprovider crates/vg-py/tests
