"""examples/python/rllib_ppo.py: RLlib PPO (new API stack) with 2 env runners on a local Ray,
2 iterations, then the learned policy evaluated beside the no-learning baseline.

Ray runs from the set-up's second environment, ``.venv-ray`` (RLlib 2.60 pins gymnasium 1.2.2
and numpy 2, which mediapipe in ``.venv`` refuses); the example runs there as a subprocess.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest
from loopback import loopback_only

ROOT = Path(__file__).resolve().parents[3]
RAY_PYTHON = ROOT / ".venv-ray" / "bin" / "python"
EXAMPLE = ROOT / "examples" / "python" / "rllib_ppo.py"


def ray_python() -> Path:
    if not RAY_PYTHON.is_file():
        if os.environ.get("CI"):
            pytest.fail(f"{RAY_PYTHON} is missing: scripts/setup.sh makes it")
        pytest.skip(f"{RAY_PYTHON} is missing: run scripts/setup.sh")
    return RAY_PYTHON


def test_rllib_ppo_trains_two_iterations_on_two_env_runners(tmp_path):
    out = tmp_path / "rllib.json"
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    # Ray's sockets live in its temporary folder: a short path (a Unix socket's is at most 107
    # bytes), removed after the test
    ray_tmp = tempfile.mkdtemp(prefix="vgray-", dir="/tmp")
    env["RAY_TMPDIR"] = ray_tmp
    # Ray on loopback only (loopback.py)
    with loopback_only() as netns:
        proc = subprocess.run(
            [*netns, str(ray_python()), str(EXAMPLE), "--iterations", "2", "--json", str(out)],
            cwd=tmp_path,
            env=env,
            capture_output=True,
            text=True,
            timeout=420,
        )
    shutil.rmtree(ray_tmp, ignore_errors=True)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    r = json.loads(out.read_text())
    h = r["history"]
    assert [row["iteration"] for row in h] == [1, 2]
    # 2 runners x 2 envs x 90 steps an iteration, each episode 90 steps long
    assert [row["env_steps"] for row in h] == [360, 720], h
    assert h[-1]["episodes"] == 8, h
    assert all(abs(row["episode_return_mean"]) < 1e6 for row in h), h
    # both runners stayed up the whole run
    assert r["runners"] == {"env_runners": 2, "healthy": 2, "restarts": 0}, r["runners"]
    ev = r["eval"]
    assert ev["policy"] == "rllib ppo" and ev["episodes"] == 3
    assert ev["baseline"]["policy"].startswith("baseline")
    assert 0.0 <= ev["sim"] <= 1.0 and "vs_baseline" in ev
