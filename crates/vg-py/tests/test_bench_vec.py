"""examples/python/bench_vec.py runs (a tiny size: a smoke test of the benchmark, whose figures
are for the README, not asserted here) against the shared MuJoCo anchor."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
RAY_PYTHON = ROOT / ".venv-ray" / "bin" / "python"
ANCHOR = ROOT.parent / "shared" / "bench" / "mujoco-hand"


def test_the_vector_env_benchmark_runs(tmp_path):
    for need, what in ((RAY_PYTHON, "scripts/setup.sh makes .venv-ray"), (ANCHOR / "gym_env.py", "the shared anchor")):
        if not need.is_file():
            if os.environ.get("CI"):
                pytest.fail(f"{need} is missing ({what})")
            pytest.skip(f"{need} is missing ({what})")
    out = tmp_path / "bench.json"
    proc = subprocess.run(
        [str(RAY_PYTHON), str(ROOT / "examples/python/bench_vec.py"), "--anchor", str(ANCHOR), "--pairs", "2",
         "--steps", "4", "--envs", "4", "--ppo-pairs", "1", "--ppo-timesteps", "2048", "--json", str(out)],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    r = json.loads(out.read_text())
    assert len(r["stepping"]["pairs"]) == 2
    for k in ("wrapper", "pool", "mujoco"):
        assert r["stepping"]["median_steps_per_s"][k] > 0
    assert r["ppo"]["pairs"][0]["vgrasp"]["timesteps"] >= 2048
    assert "Python overhead" in proc.stdout and "SB3 PPO end to end" in proc.stdout
