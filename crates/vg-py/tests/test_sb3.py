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


def test_sb3_ppo_trains_on_it():
    from stable_baselines3 import PPO

    from vgrasp.sb3 import SB3VecEnv

    vec = SB3VecEnv(GraspVectorEnv(8, threads=2))
    model = PPO("MlpPolicy", vec, n_steps=90, batch_size=180, n_epochs=2, seed=0, device="cpu")
    model.learn(total_timesteps=8 * 90 * 3)
    assert len(model.ep_info_buffer) >= 8, "the episodes reached SB3's monitor buffer"
    assert all(np.isfinite(e["r"]) for e in model.ep_info_buffer)
    action, _ = model.predict(vec.reset(), deterministic=True)
    assert action.shape == (8, 20)
