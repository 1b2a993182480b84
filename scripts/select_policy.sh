#!/usr/bin/env bash
# The rule that picks the bundled policy among training runs (docs/results.md, "Which seed"):
# the best mean hold-test success over λ = 0.5, 0.6, ..., 1.0 on the validation episodes
# (seeds 2000-2009, never the report's 1000-1009), ties broken by the higher mean grasp rate,
# then by the lower mean validation η (over the sizes where some episode grasped; a run that
# never grasps ranks last on it).
# Prints each run's figures and the choice (crates/vg-py/python/vgrasp/validation.py holds the
# rule). It evaluates no case of the report, so that the choice cannot lean on them.
#
# Usage: scripts/select_policy.sh RUN_DIR [RUN_DIR ...]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
vgrasp="${VGRASP:-$root/target/release/vgrasp}"
python="${VGRASP_PYTHON:-$root/.venv/bin/python}"
if [[ $# -eq 0 ]]; then
    echo "usage: $0 RUN_DIR [RUN_DIR ...]" >&2
    exit 2
fi
[[ -x "$vgrasp" ]] || { echo "$vgrasp: not built (cargo build --release -p vg-cli)" >&2; exit 1; }
[[ -x "$python" ]] || { echo "$python: no Python (run scripts/setup.sh, or set VGRASP_PYTHON)" >&2; exit 1; }
for run in "$@"; do
    [[ -f "$run/policy.json" ]] || { echo "$run: no policy.json" >&2; exit 1; }
done
# the rule itself is the Python package's (vgrasp.validation), which the sweeps rank by too
exec "$python" -m vgrasp.validation --vgrasp "$vgrasp" "$@"
