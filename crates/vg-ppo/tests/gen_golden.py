"""Writes golden.json: reference values for vg-ppo's GAE, Gaussian, PPO loss and running stats.

Run from anywhere with the project's Python (torch and numpy):
    .venv/bin/python crates/vg-ppo/tests/gen_golden.py
and commit the resulting crates/vg-ppo/tests/golden.json. tests/golden.rs reads it.

Everything here is computed in float64 from the formulas of cleanrl's ppo_continuous_action.py,
with two changes that vg-ppo makes on purpose:
  * a truncated transition bootstraps with V(final observation) instead of cleanrl's
    `next_done = logical_or(terminated, truncated)` (which bootstraps with 0);
  * a masked transition (non-finite data) gets advantage 0 and cuts the GAE recursion.
"""
import json
import os

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
rng = np.random.default_rng(20240601)


def gae(rewards, values, terminated, truncated, final_values, mask, last_values, gamma, lam):
    T, N = rewards.shape
    adv = np.zeros((T, N))
    last = np.zeros(N)
    for t in reversed(range(T)):
        nxt = last_values if t == T - 1 else values[t + 1]
        nxt = np.where(terminated[t], 0.0, np.where(truncated[t], final_values[t], nxt))
        cont = 1.0 - np.logical_or(terminated[t], truncated[t])
        delta = rewards[t] + gamma * nxt - values[t]
        last = delta + gamma * lam * cont * last
        last = np.where(mask[t], last, 0.0)
        adv[t] = last
    return adv, adv + values


def gae_case():
    T, N = 7, 3
    rewards = rng.normal(size=(T, N))
    values = rng.normal(size=(T, N))
    final_values = rng.normal(size=(T, N))
    last_values = rng.normal(size=N)
    terminated = np.zeros((T, N), dtype=bool)
    truncated = np.zeros((T, N), dtype=bool)
    mask = np.ones((T, N), dtype=bool)
    terminated[2, 0] = True
    truncated[4, 0] = True
    truncated[1, 1] = True
    terminated[5, 1] = True
    truncated[6, 2] = True  # truncated at the rollout's last step: final value, not last_values
    mask[3, 2] = False
    gamma, lam = 0.99, 0.95
    adv, ret = gae(rewards, values, terminated, truncated, final_values, mask, last_values,
                   gamma, lam)
    # Check of the point of the exercise: with cleanrl's logical_or, a truncation bootstraps 0.
    done = np.logical_or(terminated, truncated)
    adv_or, _ = gae(rewards, values, done, np.zeros_like(done), final_values, mask,
                    last_values, gamma, lam)
    assert not np.allclose(adv, adv_or)
    f = lambda a: a.reshape(-1).tolist()  # noqa: E731  (time-major: t * N + i)
    return {
        "num_envs": N, "gamma": gamma, "gae_lambda": lam,
        "rewards": f(rewards), "values": f(values), "final_values": f(final_values),
        "last_values": last_values.tolist(), "terminated": f(terminated),
        "truncated": f(truncated), "mask": f(mask),
        "advantages": f(adv), "returns": f(ret),
    }


def loss_case():
    B, A = 16, 3
    mean = torch.tensor(rng.normal(size=(B, A)))
    log_std = torch.tensor(rng.normal(scale=0.3, size=A))
    actions = mean + torch.exp(log_std) * torch.tensor(rng.normal(size=(B, A)))
    dist = torch.distributions.Normal(mean, log_std.exp())
    new_logp = dist.log_prob(actions).sum(1)
    entropy = dist.entropy().sum(1)
    # Log-ratios spread over [-0.5, 0.5] but kept away from the clip edges (|ratio - 1| = 0.2)
    # so that clipfrac does not depend on float32 rounding.
    lr = []
    while len(lr) < B:
        x = rng.uniform(-0.5, 0.5)
        if abs(np.exp(x) - 1.0 - 0.2) > 0.02 and abs(1.0 - np.exp(x) - 0.2) > 0.02:
            lr.append(x)
    old_logp = new_logp - torch.tensor(lr)
    advantages = torch.tensor(rng.normal(size=B))
    returns = torch.tensor(rng.normal(size=B))
    old_values = torch.tensor(rng.normal(size=B))
    new_values = old_values + torch.tensor(rng.uniform(-0.5, 0.5, size=B))
    clip, ent_coef, vf_coef = 0.2, 0.01, 0.5

    def pieces(norm_adv, clip_vloss):
        logratio = new_logp - old_logp
        ratio = logratio.exp()
        old_approx_kl = (-logratio).mean()
        approx_kl = ((ratio - 1) - logratio).mean()
        clipfrac = ((ratio - 1.0).abs() > clip).double().mean()
        mb_adv = advantages
        if norm_adv:
            mb_adv = (mb_adv - mb_adv.mean()) / (mb_adv.std() + 1e-8)
        pg1 = -mb_adv * ratio
        pg2 = -mb_adv * torch.clamp(ratio, 1 - clip, 1 + clip)
        pg_loss = torch.max(pg1, pg2).mean()
        if clip_vloss:
            v_unclipped = (new_values - returns) ** 2
            v_clipped = old_values + torch.clamp(new_values - old_values, -clip, clip)
            v_loss = 0.5 * torch.max(v_unclipped, (v_clipped - returns) ** 2).mean()
        else:
            v_loss = 0.5 * ((new_values - returns) ** 2).mean()
        ent = entropy.mean()
        loss = pg_loss - ent_coef * ent + v_loss * vf_coef
        return {
            "norm_adv": norm_adv, "clip_vloss": clip_vloss,
            "policy_loss": pg_loss.item(), "value_loss": v_loss.item(), "entropy": ent.item(),
            "old_approx_kl": old_approx_kl.item(), "approx_kl": approx_kl.item(),
            "clipfrac": clipfrac.item(), "loss": loss.item(),
        }

    f = lambda t: t.reshape(-1).tolist()  # noqa: E731
    out = {
        "batch": B, "act_dim": A, "clip_coef": clip, "ent_coef": ent_coef, "vf_coef": vf_coef,
        "mean": f(mean), "log_std": f(log_std), "actions": f(actions),
        "new_log_prob": f(new_logp), "entropy": f(entropy), "old_log_prob": f(old_logp),
        "advantages": f(advantages), "returns": f(returns), "old_values": f(old_values),
        "new_values": f(new_values),
        "cases": [pieces(True, True), pieces(True, False), pieces(False, True)],
    }
    assert 0.0 < out["cases"][0]["clipfrac"] < 1.0
    return out


class RunningMeanStd:
    """Gymnasium's / SB3's RunningMeanStd."""

    def __init__(self, shape=(), epsilon=1e-4):
        self.mean = np.zeros(shape)
        self.var = np.ones(shape)
        self.count = epsilon

    def update(self, x):
        bm, bv, bc = np.mean(x, axis=0), np.var(x, axis=0), x.shape[0]
        delta = bm - self.mean
        tot = self.count + bc
        m2 = self.var * self.count + bv * bc + delta ** 2 * self.count * bc / tot
        self.mean = self.mean + delta * bc / tot
        self.var = m2 / tot
        self.count = tot


def norm_case():
    N, D, steps, gamma, clip = 4, 3, 6, 0.9, 10.0
    obs = rng.normal(loc=[1.0, -2.0, 5.0], scale=[0.5, 2.0, 10.0], size=(steps, N, D))
    obs = obs.astype(np.float32).astype(np.float64)
    rewards = rng.normal(loc=0.5, scale=3.0, size=(steps, N)).astype(np.float32).astype(float)
    done = rng.uniform(size=(steps, N)) < 0.25
    obs_rms = RunningMeanStd(shape=(D,))
    norm_obs = []
    for t in range(steps):
        obs_rms.update(obs[t])
        norm_obs.append(np.clip((obs[t] - obs_rms.mean) / np.sqrt(obs_rms.var + 1e-8), -clip, clip))
    # SB3 VecNormalize reward scaling: G = gamma G + r; update; r / sqrt(var + eps); G[done] = 0.
    ret_rms = RunningMeanStd(shape=())
    G = np.zeros(N)
    scaled = []
    for t in range(steps):
        G = G * gamma + rewards[t]
        ret_rms.update(G)
        scaled.append(np.clip(rewards[t] / np.sqrt(ret_rms.var + 1e-8), -clip, clip))
        G[done[t]] = 0.0
    f = lambda a: np.asarray(a).reshape(-1).tolist()  # noqa: E731
    return {
        "num_envs": N, "obs_dim": D, "steps": steps, "gamma": gamma, "clip": clip,
        "obs": f(obs), "rewards": f(rewards), "done": f(done),
        "normalized_obs": f(norm_obs), "obs_mean": f(obs_rms.mean), "obs_var": f(obs_rms.var),
        "obs_count": obs_rms.count, "scaled_rewards": f(scaled), "return_var": float(ret_rms.var),
    }


golden = {
    "generator": "crates/vg-ppo/tests/gen_golden.py",
    "torch": torch.__version__,
    "numpy": np.__version__,
    "gae": gae_case(),
    "loss": loss_case(),
    "normalize": norm_case(),
}
with open(os.path.join(HERE, "golden.json"), "w") as fh:
    json.dump(golden, fh, indent=1)
    fh.write("\n")
print("wrote", os.path.join(HERE, "golden.json"))
