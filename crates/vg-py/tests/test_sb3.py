"""Stable-Baselines3 PPO on GraspVectorEnv through vgrasp.sb3.SB3VecEnv."""

from __future__ import annotations

import numpy as np
import pytest

from vgrasp import GraspVectorEnv

sb3 = pytest.importorskip("stable_baselines3")


def test_sb3_vec_env_reports_episodes_as_sb3_expects():
    from vgrasp.sb3 import SB3VecEnv

    vec = SB3VecEnv(GraspVectorEnv(3, threads=1))
    vec.seed(4)
    obs = vec.reset()
    assert obs.shape == (3, 199)
    steps = 0
    while True:
        vec.step_async(np.zeros((3, 20), np.float32))
        obs, rewards, dones, infos = vec.step_wait()
        steps += 1
        assert rewards.dtype == np.float32 and len(infos) == 3
        if dones.any():
            break
    assert dones.all(), "fixed-length episodes end together"
    for info in infos:
        assert info["TimeLimit.truncated"] is True
        assert info["terminal_observation"][195] == 1.0
        assert info["episode"]["l"] == steps
        assert np.isfinite(info["episode"]["r"])
        assert 0.0 <= info["vgrasp"]["sim"] <= 1.0
    assert (obs[:, 195] == 0.0).all()
    with pytest.raises(TypeError, match="GraspVectorEnv"):
        SB3VecEnv(object())


def test_sb3_ppo_raises_the_return_on_it():
    import importlib.util
    import sys
    from pathlib import Path

    import torch
    from stable_baselines3 import PPO

    from vgrasp.sb3 import SB3VecEnv

    # the example's own per-rollout return callback
    example = Path(__file__).resolve().parents[3] / "examples/python/sb3_ppo.py"
    spec = importlib.util.spec_from_file_location("sb3_ppo", example)
    module = importlib.util.module_from_spec(spec)
    sys.modules["sb3_ppo"] = module
    spec.loader.exec_module(module)
    torch.set_num_threads(1)  # one thread: the run is the same every time
    vec = SB3VecEnv(GraspVectorEnv(16, threads=1))
    model = PPO(
        "MlpPolicy",
        vec,
        n_steps=90,
        batch_size=360,
        seed=0,
        device="cpu",
        policy_kwargs={"net_arch": [64, 64], "log_std_init": -1.0},
    )
    returns = module.Returns()
    model.learn(total_timesteps=16 * 90 * 12, callback=returns)
    r = returns.per_rollout
    assert len(r) == 12 and all(np.isfinite(r))
    assert len(model.ep_info_buffer) >= 16, "the episodes reached SB3's monitor buffer"
    # 17,280 steps: the mean return of the last three rollouts above the first three's
    assert np.mean(r[-3:]) > np.mean(r[:3]) + 0.5, r
    action, _ = model.predict(vec.reset(), deterministic=True)
    assert action.shape == (16, 20)
