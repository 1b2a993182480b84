"""RLlib PPO (the new API stack) on the vgrasp grasp environment, with env runners on Ray.

    .venv-ray/bin/python examples/python/rllib_ppo.py --iterations 20

Each env runner creates its environments through ``register_env``: RLlib vectorises
``vgrasp.GraspEnv`` with Gymnasium's ``SyncVectorEnv`` (``num_envs_per_env_runner`` of them per
runner). RLlib 2.60 can also take a vector entry point (``gym_env_vectorize_mode=
"vector_entry_point"``), but its env runner reads a vector env's step the ``NEXT_STEP`` way
(the reset observation one step after the episode ends), while ``vgrasp.GraspVectorEnv`` resets
in the same step (``SAME_STEP``, with ``final_obs`` in ``infos``) as Gymnasium 1.x specifies for
it: through that path episodes would be cut wrongly, so the example does not use it.

Ray is started on this machine only (``127.0.0.1``, no dashboard). After training, the
learned policy's mean action is evaluated with ``vgrasp.evaluate`` beside the no-learning
baseline, as ``vgrasp eval --compare-baseline`` does.

``.venv-ray`` is the set-up's second environment (``scripts/setup.sh``): RLlib 2.60 pins
gymnasium 1.2.2 and numpy 2, which the pose step's mediapipe 0.10.21 does not accept, so Ray
lives beside ``.venv`` and reads torch and vgrasp from it.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, dataclass

import numpy as np


@dataclass
class Args:
    iterations: int = 2
    env_runners: int = 2
    envs_per_runner: int = 2
    # one rollout of 90 steps (the episode length) per environment and iteration
    rollout: int = 90
    minibatch: int = 90
    epochs: int = 4
    learning_rate: float = 3e-4
    seed: int = 0
    object: str = "sphere"
    eval_episodes: int = 3
    # logical CPUs Ray may hand out: the runners, the driver's learner, headroom
    num_cpus: int | None = None


def make_env(ctx):
    """The env creator every runner calls (``ctx`` is RLlib's ``EnvContext``)."""
    import vgrasp

    seed = ctx.get("seed", 0) + 1000 * ctx.worker_index + ctx.vector_index
    return vgrasp.GraspEnv(object=ctx.get("object", "sphere"), seed=seed)


def train(args: Args) -> dict:
    import ray
    import torch
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.tune.registry import register_env

    import vgrasp

    ray.init(
        address="local",
        _node_ip_address="127.0.0.1",
        include_dashboard=False,
        num_cpus=args.num_cpus or args.env_runners + 2,
        log_to_driver=False,
        configure_logging=False,
    )
    try:
        register_env("vgrasp-grasp", make_env)
        batch = args.env_runners * args.envs_per_runner * args.rollout
        config = (
            PPOConfig()
            .environment("vgrasp-grasp", env_config={"seed": args.seed, "object": args.object})
            .env_runners(
                num_env_runners=args.env_runners,
                num_envs_per_env_runner=args.envs_per_runner,
                rollout_fragment_length=args.rollout,
            )
            .training(
                train_batch_size_per_learner=batch,
                minibatch_size=args.minibatch,
                num_epochs=args.epochs,
                lr=args.learning_rate,
                gamma=0.99,
                lambda_=0.95,
            )
            .learners(num_learners=0)
            .debugging(seed=args.seed)
        )
        algo = config.build_algo()
        history = []
        t0 = time.perf_counter()
        for it in range(args.iterations):
            r = algo.train()
            er = r["env_runners"]
            row = {
                "iteration": it + 1,
                "env_steps": int(er.get("num_env_steps_sampled_lifetime", 0)),
                "episodes": int(er.get("num_episodes_lifetime", 0)),
                "episode_return_mean": float(er.get("episode_return_mean", float("nan"))),
                "seconds": time.perf_counter() - t0,
            }
            history.append(row)
            print(
                f"iteration {row['iteration']}: {row['env_steps']} env steps, {row['episodes']} episodes, "
                f"return {row['episode_return_mean']:.2f}, {row['seconds']:.1f} s",
                flush=True,
            )
        runners = algo.env_runner_group
        health = {
            "env_runners": runners.num_remote_env_runners(),
            "healthy": runners.num_healthy_remote_env_runners(),
            "restarts": runners.num_remote_worker_restarts(),
        }
        module = algo.get_module()
        act_dim = 20

        def policy(obs: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                out = module.forward_inference({"obs": torch.as_tensor(obs[None])})
            mean = out["action_dist_inputs"][0, :act_dim].numpy()
            return np.clip(mean, -1.0, 1.0).astype(np.float32)

        summary = vgrasp.evaluate(
            policy,
            object=args.object,
            lambda_=0.75,
            episodes=args.eval_episodes,
            seed=1000,
            compare_baseline=True,
            label="rllib ppo",
        )
        algo.stop()
    finally:
        ray.shutdown()
    return {"args": asdict(args), "history": history, "runners": health, "eval": summary}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for name, value in asdict(Args()).items():
        kind = type(value) if value is not None else int
        p.add_argument("--" + name.replace("_", "-"), type=kind, default=value)
    p.add_argument("--json", help="write the history and the evaluation here")
    ns = vars(p.parse_args())
    out = ns.pop("json")
    result = train(Args(**ns))
    ev = result["eval"]
    base = ev["baseline"]
    eta = lambda s: "-" if s["eta"] is None else f"{100 * s['eta']:.2f}%"  # noqa: E731
    print(
        f"eval on {ev['object']} λ {ev['lambda']}: Sim {100 * ev['sim']:.1f}% η {eta(ev)} "
        f"grasp {100 * ev['grasp_rate']:.0f}% | baseline Sim {100 * base['sim']:.1f}% η {eta(base)} "
        f"grasp {100 * base['grasp_rate']:.0f}%"
    )
    if out:
        with open(out, "w") as f:
            json.dump(result, f, indent=2)


if __name__ == "__main__":
    main()
