"""The validation rule that picks the bundled policy among training runs (docs/results.md,
"Which seed"), also the rule ``python -m vgrasp.ray sweep`` ranks by.

A run's validation figures are its mean hold-test success over λ = 0.5, 0.6, ..., 1.0 on the
validation episodes (seeds 2000-..., never a report's 1000-...), its mean grasp rate, and its
mean η over the sizes where some episode grasped (``None`` when none did). Runs rank by the
higher hold, then the higher grasp rate, then the lower η (a run that never grasps last on it).

    python -m vgrasp.validation --vgrasp target/release/vgrasp RUN_DIR [RUN_DIR ...]

prints each run's figures and the choice (``scripts/select_policy.sh`` runs it). It evaluates
no case of the report, so that the choice cannot lean on them.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

__all__ = ["LAMBDAS", "SEED", "main", "rank_key", "validate"]

LAMBDAS = (0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
SEED = 2000


def validate(vgrasp: str, run: str | Path, episodes: int = 10) -> dict[str, Any]:
    """The run's validation figures (``vgrasp eval --run RUN --lambda L --seed 2000``)."""
    rows = []
    for lam in LAMBDAS:
        proc = subprocess.run(
            [vgrasp, "eval", "-q", "--run", str(run), "--lambda", str(lam), "--seed", str(SEED),
             "--episodes", str(episodes), "--json"],
            capture_output=True, text=True,
        )
        if proc.returncode != 0:
            raise RuntimeError(f"vgrasp eval --run {run} --lambda {lam} failed ({proc.returncode}):\n{proc.stderr[-4000:]}")
        rows.append(json.loads(proc.stdout))
    etas = [r["eta"] for r in rows if r["eta"] is not None]
    return {
        "hold": sum(r["hold_success"] for r in rows) / len(rows),
        "grasp_rate": sum(r["grasp_rate"] for r in rows) / len(rows),
        "eta": sum(etas) / len(etas) if etas else None,
        "per_lambda": [{"lambda": lam, "hold": r["hold_success"], "grasp_rate": r["grasp_rate"], "eta": r["eta"]}
                       for lam, r in zip(LAMBDAS, rows)],
    }


def rank_key(v: dict[str, Any]):
    """Sorts best first: the higher hold, then the higher grasp rate, then the lower η."""
    return (-round(v["hold"], 9), -round(v["grasp_rate"], 9), float("inf") if v["eta"] is None else v["eta"])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m vgrasp.validation", description=__doc__.splitlines()[0])
    p.add_argument("--vgrasp", required=True, help="the vgrasp binary")
    p.add_argument("--episodes", type=int, default=10, help="episodes per size (default 10)")
    p.add_argument("runs", nargs="+", help="run folders")
    a = p.parse_args(argv)

    def pct(xs: list[float | None], d: int) -> str:
        return ", ".join("–" if x is None else f"{100 * x:.{d}f}" for x in xs)

    rows = []
    for run in a.runs:
        v = validate(a.vgrasp, run, a.episodes)
        per = v["per_lambda"]
        eta = "–" if v["eta"] is None else f"{100 * v['eta']:.2f}%"
        print(f"{run}: validation hold {100 * v['hold']:.1f}% ({pct([r['hold'] for r in per], 0)}), "
              f"grasp rate {100 * v['grasp_rate']:.1f}%, η {eta} ({pct([r['eta'] for r in per], 1)})")
        rows.append((run, v))
    best = min(rows, key=lambda rv: rank_key(rv[1]))
    print(f"chosen: {best[0]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
