"""A cleanrl-style single-file PPO (continuous actions) on vgrasp.GraspVectorEnv.

    .venv/bin/python examples/python/cleanrl_ppo.py --total-timesteps 200000

After cleanrl's ``ppo_continuous_action.py``, with two changes the grasp environment needs:
the vector env resets in the same step (Gymnasium's ``SAME_STEP`` autoreset), so a truncated
episode is bootstrapped from ``infos["final_obs"]`` rather than treated as terminal, and the
observation normaliser (a running mean and variance, as cleanrl's ``NormalizeObservation``)
lives in the script so that it also normalises those final observations. The defaults are the
bundled vgrasp settings' shape: 64 environments, 90-step rollouts, 16 minibatches, 10 epochs.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torch.distributions.normal import Normal

from vgrasp import GraspVectorEnv


@dataclass
class Args:
    total_timesteps: int = 200_000
    num_envs: int = 64
    num_steps: int = 90
    seed: int = 1
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    num_minibatches: int = 16
    update_epochs: int = 10
    clip_coef: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    threads: int | None = None
    config: str | None = None


class RunningMeanStd:
    """Running mean and variance of the observations (Chan et al.'s parallel update)."""

    def __init__(self, dim: int) -> None:
        self.mean = np.zeros(dim, np.float64)
        self.var = np.ones(dim, np.float64)
        self.count = 1e-4

    def update(self, x: np.ndarray) -> None:
        m, v, n = x.mean(0), x.var(0), x.shape[0]
        delta, total = m - self.mean, self.count + n
        self.mean = self.mean + delta * n / total
        self.var = (self.var * self.count + v * n + delta**2 * self.count * n / total) / total
        self.count = total

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return np.clip((x - self.mean) / np.sqrt(self.var + 1e-8), -10, 10).astype(np.float32)


def layer(i: int, o: int, std: float = np.sqrt(2)) -> nn.Linear:
    lin = nn.Linear(i, o)
    nn.init.orthogonal_(lin.weight, std)
    nn.init.constant_(lin.bias, 0.0)
    return lin


class Agent(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int) -> None:
        super().__init__()
        self.critic = nn.Sequential(
            layer(obs_dim, 64), nn.Tanh(), layer(64, 64), nn.Tanh(), layer(64, 1, 1.0)
        )
        self.actor_mean = nn.Sequential(
            layer(obs_dim, 64), nn.Tanh(), layer(64, 64), nn.Tanh(), layer(64, act_dim, 0.01)
        )
        self.actor_logstd = nn.Parameter(torch.full((1, act_dim), -1.0))

    def value(self, x: torch.Tensor) -> torch.Tensor:
        return self.critic(x).squeeze(-1)

    def act(self, x: torch.Tensor, action: torch.Tensor | None = None):
        mean = self.actor_mean(x)
        dist = Normal(mean, self.actor_logstd.expand_as(mean).exp())
        if action is None:
            action = dist.sample()
        return action, dist.log_prob(action).sum(1), dist.entropy().sum(1), self.value(x)


def train(args: Args) -> list[float]:
    """Trains and returns the mean return of the episodes that ended in each iteration."""
    torch.manual_seed(args.seed)
    envs = GraspVectorEnv(args.num_envs, config=args.config, threads=args.threads)
    n, od = args.num_envs, envs.single_observation_space.shape[0]
    ad = envs.single_action_space.shape[0]
    agent = Agent(od, ad)
    opt = torch.optim.Adam(agent.parameters(), lr=args.learning_rate, eps=1e-5)
    norm = RunningMeanStd(od)
    batch = n * args.num_steps
    minibatch = batch // args.num_minibatches
    iterations = args.total_timesteps // batch
    obs_b = torch.zeros((args.num_steps, n, od))
    act_b = torch.zeros((args.num_steps, n, ad))
    logp_b = torch.zeros((args.num_steps, n))
    rew_b = torch.zeros((args.num_steps, n))
    done_b = torch.zeros((args.num_steps, n))
    val_b = torch.zeros((args.num_steps, n))
    raw, _ = envs.reset(seed=args.seed)
    norm.update(raw)
    obs = torch.from_numpy(norm(raw))
    returns: list[float] = []
    for it in range(iterations):
        frac = 1.0 - it / iterations
        opt.param_groups[0]["lr"] = frac * args.learning_rate
        ended: list[float] = []
        for t in range(args.num_steps):
            with torch.no_grad():
                action, logp, _, value = agent.act(obs)
            obs_b[t], act_b[t], logp_b[t], val_b[t] = obs, action, logp, value
            raw, reward, terminated, truncated, infos = envs.step(
                np.clip(action.numpy(), -1.0, 1.0)
            )
            reward = torch.as_tensor(reward, dtype=torch.float32)
            if "final_obs" in infos:
                # bootstrap the truncated episodes from their last observation
                cut = np.flatnonzero(truncated & ~terminated)
                if cut.size:
                    with torch.no_grad():
                        v = agent.value(torch.from_numpy(norm(infos["final_obs"][cut])))
                    reward[cut] += args.gamma * v
                ended += [float(r) for r in infos["final_info"]["episode_return"][infos["_final_info"]]]
            rew_b[t] = reward
            done_b[t] = torch.as_tensor(terminated | truncated, dtype=torch.float32)
            norm.update(raw)
            obs = torch.from_numpy(norm(raw))
        with torch.no_grad():
            next_value = agent.value(obs)
            adv = torch.zeros_like(rew_b)
            last = torch.zeros(n)
            for t in reversed(range(args.num_steps)):
                nv = next_value if t == args.num_steps - 1 else val_b[t + 1]
                nonterminal = 1.0 - done_b[t]
                delta = rew_b[t] + args.gamma * nv * nonterminal - val_b[t]
                last = delta + args.gamma * args.gae_lambda * nonterminal * last
                adv[t] = last
            ret = adv + val_b
        b_obs, b_act = obs_b.reshape(-1, od), act_b.reshape(-1, ad)
        b_logp, b_adv, b_ret = logp_b.reshape(-1), adv.reshape(-1), ret.reshape(-1)
        for _ in range(args.update_epochs):
            for idx in torch.randperm(batch).split(minibatch):
                _, logp, entropy, value = agent.act(b_obs[idx], b_act[idx])
                ratio = (logp - b_logp[idx]).exp()
                a = b_adv[idx]
                a = (a - a.mean()) / (a.std() + 1e-8)
                pg = torch.max(-a * ratio, -a * ratio.clamp(1 - args.clip_coef, 1 + args.clip_coef))
                loss = (
                    pg.mean()
                    + args.vf_coef * 0.5 * ((value - b_ret[idx]) ** 2).mean()
                    - args.ent_coef * entropy.mean()
                )
                opt.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
                opt.step()
        if ended:
            returns.append(float(np.mean(ended)))
    envs.close()
    return returns


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    for name, default in vars(Args()).items():
        kind = type(default) if default is not None else str
        p.add_argument(f"--{name.replace('_', '-')}", type=kind, default=default)
    args = Args(**vars(p.parse_args()))
    start = time.monotonic()
    r = train(args)
    if not r:
        raise SystemExit("no episode ended: give more --total-timesteps")
    k = max(1, len(r) // 5)
    print(
        f"mean episode return: first {k} iterations {np.mean(r[:k]):.2f}, last {k} "
        f"{np.mean(r[-k:]):.2f} ({len(r)} iterations, {time.monotonic() - start:.0f} s)"
    )


if __name__ == "__main__":
    main()
