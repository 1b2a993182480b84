"""Stable-Baselines3 PPO on the vgrasp grasp environment (64 environments on Rust threads).

    .venv/bin/python examples/python/sb3_ppo.py --steps 200000

prints the mean episode return of the first and the last rollouts and saves the model. The
environment's actions are in [-1, 1] (scaled inside as `vgrasp train` scales them); the
settings are the bundled ones unless --config names a `vgrasp train --config` file.
"""

from __future__ import annotations

import argparse

import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback

from vgrasp import GraspVectorEnv
from vgrasp.sb3 import SB3VecEnv


class Returns(BaseCallback):
    """The mean return of the episodes that ended in each rollout."""

    def __init__(self) -> None:
        super().__init__()
        self.per_rollout: list[float] = []
        self._now: list[float] = []

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            if "episode" in info:
                self._now.append(info["episode"]["r"])
        return True

    def _on_rollout_end(self) -> None:
        if self._now:
            self.per_rollout.append(float(np.mean(self._now)))
        self._now = []


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=200_000, help="environment steps")
    p.add_argument("--envs", type=int, default=64)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--config", help="a vgrasp run-config TOML (default: the bundled settings)")
    p.add_argument("--out", default="sb3_ppo_grasp", help="where the model is saved")
    a = p.parse_args()
    vec = SB3VecEnv(GraspVectorEnv(a.envs, config=a.config))
    # the bundled vgrasp settings' shape: 90-step rollouts, 16 minibatches, 10 epochs
    model = PPO(
        "MlpPolicy",
        vec,
        n_steps=90,
        batch_size=a.envs * 90 // 16,
        n_epochs=10,
        learning_rate=3e-4,
        policy_kwargs={"net_arch": [64, 64], "log_std_init": -1.0},
        seed=a.seed,
        device="cpu",
        verbose=0,
    )
    returns = Returns()
    model.learn(total_timesteps=a.steps, callback=returns)
    r = returns.per_rollout
    if not r:
        raise SystemExit("no episode ended: give more --steps")
    k = max(1, len(r) // 5)
    print(
        f"mean episode return: first {k} rollouts {np.mean(r[:k]):.2f}, "
        f"last {k} {np.mean(r[-k:]):.2f} ({len(r)} rollouts, {a.steps} steps)"
    )
    model.save(a.out)
    print(f"saved {a.out}.zip")


if __name__ == "__main__":
    main()
