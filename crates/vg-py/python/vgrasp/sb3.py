"""Stable-Baselines3's ``VecEnv`` over :class:`vgrasp.GraspVectorEnv`.

SB3 2.x trains on its own ``VecEnv`` interface, not on Gymnasium's ``VectorEnv``; this adapter
is the thin layer between them (no copies beyond the vector env's own). An episode's end gives
SB3 what its ``Monitor`` and bootstrapping read: ``terminal_observation``,
``TimeLimit.truncated`` and ``episode`` (``r`` the return, ``l`` the length), plus the episode's
vgrasp summary under ``vgrasp``. Importing this module needs ``stable-baselines3``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from vgrasp.env import GraspVectorEnv


class SB3VecEnv(VecEnv):
    """``vec = SB3VecEnv(GraspVectorEnv(64))``, then ``PPO("MlpPolicy", vec)``."""

    def __init__(self, env: GraspVectorEnv) -> None:
        if not isinstance(env, GraspVectorEnv):
            raise TypeError(f"env: expected a vgrasp.GraspVectorEnv, got {type(env).__name__}")
        self.env = env
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)
        self._actions: np.ndarray | None = None
        self._start = time.monotonic()

    def reset(self) -> np.ndarray:
        # SB3 seeds env i with seed + i; the vector env seeds env i from (seed, i) itself
        seed = self._seeds[0]
        obs, _ = self.env.reset(seed=seed)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        if self._actions is None:
            raise RuntimeError("step_wait without step_async")
        obs, rewards, terminated, truncated, infos = self.env.step(self._actions)
        self._actions = None
        dones = terminated | truncated
        out: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            final = infos["final_info"]
            for i in np.flatnonzero(dones):
                info = out[i]
                info["terminal_observation"] = infos["final_obs"][i]
                info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                summary = {k: v[i] for k, v in final.items() if not k.startswith("_")}
                info["episode"] = {
                    "r": float(summary["episode_return"]),
                    "l": int(summary["length"]),
                    "t": round(time.monotonic() - self._start, 6),
                }
                info["vgrasp"] = summary
        return obs, rewards.astype(np.float32), dones, out

    def close(self) -> None:
        self.env.close()

    def _indices(self, indices: None | int | Sequence[int]) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)

    def get_attr(self, attr_name: str, indices: None | int | Sequence[int] = None) -> list[Any]:
        value = getattr(self.env, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: None | int | Sequence[int] = None) -> None:
        raise AttributeError(f"set_attr: the environments of a GraspVectorEnv share {attr_name!r}")

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
        raise AttributeError(f"env_method: {method_name!r} is not available per environment")

    def env_is_wrapped(self, wrapper_class: type, indices: None | int | Sequence[int] = None) -> list[bool]:
        return [False for _ in self._indices(indices)]
