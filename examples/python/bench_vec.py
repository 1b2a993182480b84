"""The Python face's cost, against the Rust pool and against the MuJoCo anchor, in one run.

    .venv-ray/bin/python examples/python/bench_vec.py --anchor ../shared/bench/mujoco-hand

Measures, in alternating pairs so that the machine's noise falls on every side alike:

1. **Stepping.** env steps/s of ``vgrasp.GraspVectorEnv(64)`` with random actions (the
   Gymnasium wrapper), of its Rust pool stepped directly (the extension's own call, no
   wrapper), and of Gymnasium's ``AsyncVectorEnv`` over 64 copies of the anchor's MuJoCo env
   (``gym_env.py``); the Python overhead is the wrapper's time over the pool's.
2. **SB3 PPO end to end.** The same PPO (``MlpPolicy`` 64x64, rollouts of 16,384 steps, batch
   512, 10 epochs, one torch thread) on ``vgrasp.sb3.SB3VecEnv(GraspVectorEnv(64))`` and on the
   anchor's best configuration (``DummyVecEnv(8)``, ``n_steps`` 2048: the anchor's README).

It needs a Python with vgrasp, stable-baselines3 and mujoco 4.0.1 (``.venv-ray`` has them all
after ``scripts/setup.sh``). The anchor folder is read-only where it is laid out; nothing is
written there. Figures are ratios of the same run; ``--json`` keeps every pair.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np


def rate(step, actions: np.ndarray, steps: int) -> float:
    """env steps/s of ``step(actions)`` called ``steps`` times (after two warm-up calls)."""
    for _ in range(2):
        step(actions)
    t0 = time.perf_counter()
    for _ in range(steps):
        step(actions)
    return steps * actions.shape[0] / (time.perf_counter() - t0)


def bench_stepping(anchor: Path, pairs: int, steps: int, num_envs: int) -> dict:
    import gymnasium as gym

    from vgrasp import GraspVectorEnv

    sys.path.insert(0, str(anchor))
    import gym_env  # the anchor's MuJoCo env

    rng = np.random.default_rng(0)
    ours = GraspVectorEnv(num_envs, seed=0)
    ours.reset(seed=0)
    mj = gym.vector.AsyncVectorEnv([lambda: gym_env.HandGraspEnv() for _ in range(num_envs)])
    mj.reset(seed=0)
    act = rng.uniform(-1, 1, (num_envs, 20)).astype(np.float32)
    rows = []
    for k in range(pairs):
        order = ["wrapper", "pool", "mujoco"] if k % 2 == 0 else ["mujoco", "pool", "wrapper"]
        row = {}
        for what in order:
            if what == "wrapper":
                row[what] = rate(ours.step, act, steps)
            elif what == "pool":
                row[what] = rate(ours._pool.step, act, steps)
            else:
                row[what] = rate(mj.step, act.astype(np.float64), steps)
        rows.append(row)
        print(
            f"pair {k + 1}/{pairs}: GraspVectorEnv {row['wrapper']:.0f}, Rust pool {row['pool']:.0f}, "
            f"AsyncVectorEnv(MuJoCo) {row['mujoco']:.0f} env steps/s",
            flush=True,
        )
    ours.close()
    mj.close()
    med = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
    overhead = [r["pool"] / r["wrapper"] - 1 for r in rows]
    vs_mj = [r["wrapper"] / r["mujoco"] for r in rows]
    return {
        "pairs": rows,
        "median_steps_per_s": med,
        "python_overhead": {"median": statistics.median(overhead), "min": min(overhead), "max": max(overhead)},
        "wrapper_over_async_mujoco": {"median": statistics.median(vs_mj), "min": min(vs_mj), "max": max(vs_mj)},
    }


def ppo_run(which: str, anchor: Path, timesteps: int) -> dict:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    torch.set_num_threads(1)
    if which == "vgrasp":
        from vgrasp import GraspVectorEnv
        from vgrasp.sb3 import SB3VecEnv

        venv, n_steps = SB3VecEnv(GraspVectorEnv(64, seed=0)), 256
    else:
        sys.path.insert(0, str(anchor))
        import gym_env

        venv, n_steps = DummyVecEnv([gym_env.make_env for _ in range(8)]), 2048
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=512, n_epochs=10, device="cpu", verbose=0, seed=0)
    t0 = time.perf_counter()
    model.learn(total_timesteps=timesteps)
    wall = time.perf_counter() - t0
    venv.close()
    return {"which": which, "timesteps": model.num_timesteps, "wall_s": wall, "steps_per_s": model.num_timesteps / wall}


def bench_ppo(anchor: Path, pairs: int, timesteps: int) -> dict:
    rows = []
    for k in range(pairs):
        order = ["vgrasp", "mujoco"] if k % 2 == 0 else ["mujoco", "vgrasp"]
        row = {w: ppo_run(w, anchor, timesteps) for w in order}
        rows.append(row)
        print(
            f"PPO pair {k + 1}/{pairs}: ours {row['vgrasp']['steps_per_s']:.0f}, "
            f"anchor {row['mujoco']['steps_per_s']:.0f} env steps/s end to end ({row['vgrasp']['timesteps']} steps)",
            flush=True,
        )
    ratio = [r["vgrasp"]["steps_per_s"] / r["mujoco"]["steps_per_s"] for r in rows]
    return {"pairs": rows, "ours_over_anchor": {"median": statistics.median(ratio), "min": min(ratio), "max": max(ratio)}}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--anchor", required=True, help="the MuJoCo anchor folder (../shared/bench/mujoco-hand)")
    p.add_argument("--pairs", type=int, default=6, help="alternating pairs of the stepping measurement")
    p.add_argument("--steps", type=int, default=60, help="vector steps per measurement")
    p.add_argument("--envs", type=int, default=64)
    p.add_argument("--ppo-pairs", type=int, default=2, help="alternating pairs of PPO runs (0: none)")
    p.add_argument("--ppo-timesteps", type=int, default=49_152, help="env steps per PPO run (3 rollouts)")
    p.add_argument("--json", help="write every figure here")
    a = p.parse_args()
    anchor = Path(a.anchor).resolve()
    if not (anchor / "gym_env.py").is_file():
        raise SystemExit(f"error: {anchor}/gym_env.py not found: --anchor names the MuJoCo anchor folder")
    out = {"stepping": bench_stepping(anchor, a.pairs, a.steps, a.envs)}
    s = out["stepping"]
    print(
        f"stepping, medians of {a.pairs} pairs: Python overhead {100 * s['python_overhead']['median']:.1f}% "
        f"over the Rust pool (range {100 * s['python_overhead']['min']:.1f} to {100 * s['python_overhead']['max']:.1f}%); "
        f"GraspVectorEnv {s['wrapper_over_async_mujoco']['median']:.2f}x AsyncVectorEnv over MuJoCo"
    )
    if a.ppo_pairs:
        out["ppo"] = bench_ppo(anchor, a.ppo_pairs, a.ppo_timesteps)
        r = out["ppo"]["ours_over_anchor"]
        print(f"SB3 PPO end to end: ours {r['median']:.2f}x the anchor's (range {r['min']:.2f}-{r['max']:.2f})")
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
