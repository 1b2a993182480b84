#!/usr/bin/env bash
# The rule that picks the bundled policy among training runs (docs/results.md, "Which seed"):
# the best mean hold-test success over λ = 0.5, 0.6, ..., 1.0 on the validation episodes
# (seeds 2000-2009, never the report's 1000-1009), ties broken by the higher mean grasp rate,
# then by the lower mean validation η (over the sizes where some episode grasped; a run that
# never grasps ranks last on it).
# Prints each run's figures and the choice. It evaluates no case of the report, so that the
# choice cannot lean on them.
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
lambdas=(0.5 0.6 0.7 0.8 0.9 1.0)
rows=()
for run in "$@"; do
    evals=()
    for l in "${lambdas[@]}"; do
        evals+=("$("$vgrasp" eval -q --run "$run" --lambda "$l" --seed 2000 --episodes 10 --json)")
    done
    rows+=("$("$python" - "$run" "${evals[@]}" <<'PY'
import json, sys
run, evals = sys.argv[1], [json.loads(e) for e in sys.argv[2:]]
h = [e["hold_success"] for e in evals]
g = [e["grasp_rate"] for e in evals]
eta = [e["eta"] for e in evals]  # null where no episode grasped
known = [x for x in eta if x is not None]
print(json.dumps({"run": run, "hold": sum(h) / len(h), "grasp": sum(g) / len(g),
                  "eta": sum(known) / len(known) if known else None, "holds": h, "etas": eta}))
PY
)")
done
"$python" - "${rows[@]}" <<'PY'
import json, sys
rows = [json.loads(r) for r in sys.argv[1:]]
def pct(xs, d):
    return ", ".join("–" if x is None else f"{100 * x:.{d}f}" for x in xs)
for r in rows:
    eta = "–" if r["eta"] is None else f"{100 * r['eta']:.2f}%"
    print(f"{r['run']}: validation hold {100 * r['hold']:.1f}% ({pct(r['holds'], 0)}), "
          f"grasp rate {100 * r['grasp']:.1f}%, η {eta} ({pct(r['etas'], 1)})")
inf = float("inf")
best = min(rows, key=lambda r: (-round(r["hold"], 9), -round(r["grasp"], 9),
                                inf if r["eta"] is None else r["eta"]))
print(f"chosen: {best['run']}")
PY
