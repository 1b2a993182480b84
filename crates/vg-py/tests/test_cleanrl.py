"""examples/python/cleanrl_ppo.py, the cleanrl-style single-file PPO, on a short seeded run."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np

EXAMPLE = Path(__file__).resolve().parents[3] / "examples/python/cleanrl_ppo.py"


def test_cleanrl_style_ppo_raises_the_return():
    import torch

    spec = importlib.util.spec_from_file_location("cleanrl_ppo", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    sys.modules["cleanrl_ppo"] = module
    spec.loader.exec_module(module)
    torch.set_num_threads(1)  # one thread: the run is the same every time
    r = module.train(module.Args(total_timesteps=16 * 90 * 12, num_envs=16, threads=1, seed=0))
    assert len(r) == 12 and all(np.isfinite(r))
    # 17,280 steps: the mean return of the last three iterations above the first three's
    assert np.mean(r[-3:]) > np.mean(r[:3]) + 0.5, r
