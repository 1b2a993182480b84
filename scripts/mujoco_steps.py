"""N control periods of the MuJoCo anchor's `contact` scenario, for instruction counts.

The MuJoCo side of `crates/vg-hand/examples/anchor_steps.rs`: the same closed grasp, each control
period 4 steps of 1/120 s (`mj_step` in C), controls from the anchor's own scenario. Run under
callgrind at two lengths and take the difference, which leaves out Python's start-up and the
model load:

    valgrind --tool=callgrind PY scripts/mujoco_steps.py 500
    valgrind --tool=callgrind PY scripts/mujoco_steps.py 2500

PY is a Python with mujoco and numpy; the anchor folder defaults to ../shared/bench/mujoco-hand
(the `MUJOCO_HAND` environment variable overrides it).
"""
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ANCHOR = os.environ.get("MUJOCO_HAND", os.path.join(HERE, "..", "..", "shared", "bench", "mujoco-hand"))
sys.path.insert(0, ANCHOR)

import mujoco  # noqa: E402
import bench_physics as bp  # noqa: E402


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 2000
    m = bp.load()
    state, ctrls = bp.make_scenario(m, "contact")
    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, state, bp.STATE_SPEC)
    for k in range(n):
        d.ctrl[:] = ctrls[(k // bp.CTRL_STEPS) % len(ctrls), k % bp.CTRL_STEPS]
        mujoco.mj_step(m, d, nstep=bp.SUBSTEPS)
    print(f"{n} control periods, {d.ncon} contacts at the end")


if __name__ == "__main__":
    main()
