"""The Gymnasium classes over the Rust environment (``vgrasp._vgrasp``)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from vgrasp import _vgrasp


def _objects(object: str | os.PathLike | Sequence[str]) -> list[str]:
    if isinstance(object, os.PathLike):
        return [os.fspath(object)]
    if isinstance(object, str) and object.strip().lower().endswith(_MESH_EXTENSIONS):
        return [object.strip()]
    if isinstance(object, str):
        return [o.strip() for o in object.split(",")]
    if isinstance(object, Sequence) and all(isinstance(o, str) for o in object):
        return list(object)
    raise TypeError(f"object: expected a name or a sequence of names, got {object!r}")


_MESH_EXTENSIONS = (".obj", ".stl", ".ply", ".glb", ".gltf")


def _lambda_range(lambda_range: Sequence[float]) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in lambda_range)
    except (TypeError, ValueError) as e:
        raise TypeError(f"lambda_range: expected two numbers, got {lambda_range!r}") from e
    return lo, hi


def _path(name: str, value: str | os.PathLike[str] | None) -> str | None:
    if value is None:
        return None
    if not isinstance(value, (str, os.PathLike)):
        raise TypeError(f"{name}: expected a path, got {value!r}")
    return os.fspath(value)


def _seed(seed: int | None) -> int | None:
    if seed is None:
        return None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise TypeError(f"seed: expected a non-negative int or None, got {seed!r}")
    return int(seed)


def _checked_reset(seed: int | None, options: dict[str, Any] | None) -> int | None:
    if options:
        raise ValueError(f"options: none are supported, got {sorted(options)}")
    return _seed(seed)


class _FirstSeed:
    """The constructor's ``seed``: used by the first ``reset`` that is given none."""

    def __init__(self, seed: int | None) -> None:
        self._seed = seed

    def take(self, seed: int | None) -> int | None:
        if seed is None and self._seed is not None:
            seed, self._seed = self._seed, None
        return seed


def _spaces(obs_dim: int, act_dim: int) -> tuple[spaces.Box, spaces.Box]:
    observation = spaces.Box(-np.inf, np.inf, shape=(obs_dim,), dtype=np.float32)
    # a policy's outputs: scaled to rad/s (and m/s for a learned wrist) inside, as in training
    action = spaces.Box(-1.0, 1.0, shape=(act_dim,), dtype=np.float32)
    return observation, action


class GraspEnv(gym.Env):
    """One virtual hand grasping one object, following a reference grasp motion.

    Args:
        reference: a reference motion file (``vgrasp reconstruct``'s output); default the
            bundled sphere grasp.
        object: ``"sphere"``, ``"cube"``, ``"cylinder"``, or several (a list, or comma-separated),
            sampled at each reset; or a mesh file (``.obj``, ``.stl``, ``.ply``, ``.glb``,
            ``.gltf``, as a string or a path), with its units, density and orientation from
            ``config``'s ``[env.object.mesh]`` (docs/objects.md).
        lambda_range: the size factor range sampled at reset.
        hand: ``"normal"``, ``"long"``, ``"short"``, ``"irregular"`` or a hand-spec TOML; default
            the settings file's (``normal``).
        config: a run-config TOML (``vgrasp train --config``'s format: its ``hand`` and
            ``[env]`` are used); default the bundled training settings.
        seed: seeds the first ``reset`` when it is given no seed.
        render_mode: ``None``, or ``"rgb_array"``: ``render()`` returns the scene as a
            ``uint8 [height, width, 3]`` image from the project's renderer (``vgrasp render``'s:
            the hand, the reference hand as a red ghost, the object), framed on the first frame
            after each reset.
        render_size: ``(width, height)`` of the images, pixels; default ``(640, 480)``.

    Observations are ``float32`` (199 values with the bundled settings: Eq. 4-6, palm frame).
    Actions are ``float32`` in ``[-1, 1]``, scaled to the joints' velocity targets (and the
    wrist's velocity) exactly as ``vgrasp train`` scales a policy's outputs. ``info`` has every
    reward term (``reward_terms``), the tips' physical contact (``tip_contact``) and proximity
    (``tip_near``), the deepest penetration (``penetration``, m) and, on the last step of an
    episode only, its summary (``episode``: Sim, ``eta`` and ``eta_step``, ...). A value that
    does not exist is left out, not ``None`` (``episode`` before the last step, ``eta`` when the
    five tips never all touched: ``info["episode"].get("eta")``), so that Gymnasium's
    ``SyncVectorEnv`` and ``AsyncVectorEnv`` can merge the infos. After an episode,
    ``hold_test()`` runs the 2 s hold test.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        reference: str | os.PathLike[str] | None = None,
        object: str | Sequence[str] = "sphere",
        lambda_range: Sequence[float] = (0.5, 1.0),
        hand: str | os.PathLike[str] | None = None,
        config: str | os.PathLike[str] | None = None,
        seed: int | None = None,
        render_mode: str | None = None,
        render_size: Sequence[int] = (640, 480),
    ) -> None:
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode: {render_mode!r}; expected None or 'rgb_array'")
        try:
            width, height = (int(v) for v in render_size)
        except (TypeError, ValueError) as e:
            raise TypeError(f"render_size: expected (width, height), got {render_size!r}") from e
        if not (1 <= width <= 8192 and 1 <= height <= 8192):
            raise ValueError(f"render_size: each side 1 to 8192 pixels, got {render_size!r}")
        self.render_mode = render_mode
        self._render_size = (width, height)
        self._env = _vgrasp.Env(
            reference=_path("reference", reference),
            object=_objects(object),
            lambda_range=_lambda_range(lambda_range),
            hand=_path("hand", hand),
            config=_path("config", config),
        )
        self._seeds = _FirstSeed(_seed(seed))
        self.observation_space, self.action_space = _spaces(self._env.obs_dim, self._env.act_dim)
        self.metadata = {**self.metadata, "render_fps": self._env.control_hz}

    @property
    def episode_steps(self) -> int:
        """Control steps per episode."""
        return self._env.episode_steps

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        seed = _checked_reset(seed, options)
        super().reset(seed=seed)
        return self._env.reset(self._seeds.take(seed)), {}

    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = np.ascontiguousarray(action, dtype=np.float32).reshape(-1)
        return self._env.step(a)

    def render(self) -> np.ndarray | None:
        """The scene now as ``uint8 [height, width, 3]`` under ``render_mode="rgb_array"``;
        ``None`` without a render mode."""
        if self.render_mode is None:
            return None
        if not any(os.environ.get(k) for k in ("DISPLAY", "WAYLAND_DISPLAY", "XDG_RUNTIME_DIR")):
            # headless: Mesa's device-selection layer has no display to ask, and says so
            os.environ.setdefault("NODEVICE_SELECT", "1")
        width, height = self._render_size
        return self._env.render(width, height)

    def hold_test(self, seconds: float = 2.0) -> dict[str, Any]:
        """The hold test of the episode that just ended: the support removed, ``seconds`` under
        gravity with the grip kept; passes within 5 mm of the palm and under 1 cm/s."""
        return self._env.hold_test(float(seconds))

    def joint_angles(self) -> tuple[np.ndarray, np.ndarray]:
        """The simulated and the reference joint angles now, radians."""
        return self._env.joint_angles()


class GraspVectorEnv(VectorEnv):
    """``num_envs`` grasp environments stepped in parallel on Rust threads (the GIL released).

    The arguments are ``GraspEnv``'s, plus ``num_envs`` and ``threads`` (worker threads, default
    all cores). Autoreset is ``SAME_STEP``: an environment whose episode ends is reset within the
    step, ``obs`` has its new episode's first observation and ``infos["final_obs"]`` (masked by
    ``infos["_final_obs"]``) its last one; ``infos["final_info"]`` (masked by
    ``infos["_final_info"]``) has the ended episodes' summaries. ``infos`` also has per-env
    arrays ``reward_terms`` (``num_envs × 10``, in ``vgrasp.reward_term_names()`` order),
    ``tip_contact`` and ``tip_near`` (``num_envs × 5``) and ``penetration``. Environment ``i`` of
    ``reset(seed=s)`` is seeded from ``(s, i)``. Each step copies the observations once, out of
    the pool's buffer into a new array.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int,
        reference: str | os.PathLike[str] | None = None,
        object: str | Sequence[str] = "sphere",
        lambda_range: Sequence[float] = (0.5, 1.0),
        hand: str | os.PathLike[str] | None = None,
        config: str | os.PathLike[str] | None = None,
        seed: int | None = None,
        render_mode: str | None = None,
        threads: int | None = None,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise TypeError(f"num_envs: expected an int, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError(f"render_mode: {render_mode!r} is not supported (only None)")
        if threads is not None and (not isinstance(threads, int) or threads < 1):
            raise TypeError(f"threads: expected a positive int or None, got {threads!r}")
        self._pool = _vgrasp.VectorEnv(
            int(num_envs),
            reference=_path("reference", reference),
            object=_objects(object),
            lambda_range=_lambda_range(lambda_range),
            hand=_path("hand", hand),
            config=_path("config", config),
            threads=threads,
        )
        self.num_envs = self._pool.num_envs
        self.render_mode = render_mode
        self._seeds = _FirstSeed(_seed(seed))
        self.single_observation_space, self.single_action_space = _spaces(
            self._pool.obs_dim, self._pool.act_dim
        )
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        seed = _checked_reset(seed, options)
        super().reset(seed=seed)
        return self._pool.reset(self._seeds.take(seed)), {}

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        a = np.ascontiguousarray(actions, dtype=np.float32).reshape(
            self.num_envs, self.single_action_space.shape[0]
        )
        obs, rewards, terminated, truncated, final_obs, infos = self._pool.step(a)
        ended = terminated | truncated
        episodes = infos.pop("episodes")
        if ended.any():
            infos["final_obs"] = np.where(ended[:, None], final_obs, 0.0).astype(np.float32)
            infos["_final_obs"] = ended.copy()
            summary: dict[str, Any] = {}
            for i, ep in episodes:
                for k, v in ep.items():
                    summary.setdefault(k, [None] * self.num_envs)[i] = v
            final_info = {k: np.array(v, dtype=object) for k, v in summary.items()}
            final_info.update({f"_{k}": ended.copy() for k in summary})
            infos["final_info"] = final_info
            infos["_final_info"] = ended.copy()
        return obs, rewards.astype(np.float64), terminated, truncated, infos
