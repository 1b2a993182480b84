"""What moving the wrist alone can give: a no-learning controller that plays the reference's
feedforward (zero finger residuals) and moves the palm after the object's observed displacement,
against the baseline that keeps the palm still, on the same episodes.

With ``[env.wrist] mode = "learned"`` the observation ends with the palm's offset from its start
(in the start palm frame) and the object's offset from its nominal place as the moving palm sees
it (its placement offset less the palm's), in m; the wrist's actions are palm speeds in [-1, 1]
of ``max-speed``. The controller drives the second to zero at full speed. It follows the
object's centre, not the grasp's, and it cannot move the palm into the object.

    python examples/python/oracle_wrist.py --config docs/sizes/settings.toml \\
        --reference docs/sizes/sphere-sizes.json --lambdas 0.5,0.75,1.0
"""

from __future__ import annotations

import argparse

import numpy as np

import vgrasp


def oracle(control_hz: float = 30.0, max_speed: float = 0.05, sign: float = 1.0):
    """The wrist controller, as a policy from the observation to actions in [-1, 1]; ``sign``
    -1 moves the palm away from the object instead (a check of the frames)."""

    step = max_speed / control_hz

    def policy(obs: np.ndarray) -> np.ndarray:
        a = np.zeros(20 + 3, dtype=np.float32)  # the 20 finger residuals, the 3 palm speeds
        seen = obs[-3:]  # the object's offset from its nominal place, from the moving palm
        a[-3:] = np.clip(sign * seen / step, -1.0, 1.0)
        return a

    return policy


def compare(config: str, reference: str | None, obj: str, lambdas, episodes: int, seed: int):
    """Rows of (λ, the baseline's summary, the wrist controller's) on the same episodes."""
    rows = []
    for lam in lambdas:
        kw = dict(object=obj, lambda_=lam, episodes=episodes, seed=seed, reference=reference, config=config)
        rows.append((lam, vgrasp.evaluate(None, **kw), vgrasp.evaluate(oracle(), **kw)))
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--config", required=True, help="run settings with [env.wrist] mode = \"learned\"")
    p.add_argument("--reference", default=None, help="reference motion (default: the bundled one)")
    p.add_argument("--object", default="sphere")
    p.add_argument("--lambdas", default="0.5,0.75,1.0")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=1000)
    a = p.parse_args()
    lambdas = [float(x) for x in a.lambdas.split(",")]
    fmt = lambda r: "–" if r["eta"] is None else f"{100 * r['eta']:.2f}%"  # noqa: E731
    print("| λ | baseline η / grasp / hold | wrist follows the object η / grasp / hold |")
    print("|---|---|---|")
    for lam, base, wrist in compare(a.config, a.reference, a.object, lambdas, a.episodes, a.seed):
        cells = [f"{fmt(r)} / {100 * r['grasp_rate']:.0f}% / {100 * r['hold_success']:.0f}%" for r in (base, wrist)]
        print(f"| {lam} | {cells[0]} | {cells[1]} |")


if __name__ == "__main__":
    main()
