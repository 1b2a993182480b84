"""MuJoCo's side of `vgrasp bench physics --mujoco DIR`, kept running between measurements.

`vgrasp` embeds this file, runs `PY mujoco_slices.py DIR SCENARIO` and alternates short
measurements of its own physics with MuJoCo's on the same machine, so that load which comes and
goes hits both sides alike. DIR is the anchor folder (`bench_physics.py`, `hand.xml`); the model,
scenario and timed loops are its own (`load`, `make_scenario`, `run_rollout`, `run_single`).

Protocol, one line each way: after loading, this prints `{"timestep": dt}`; then for every input
line `rollout SECONDS` or `single SECONDS` it runs that loop for that long and prints
`{"steps_per_second": rate}`, and for `accuracy SIM_SECONDS` it plays that much simulated time,
untimed, and prints the accuracy figures `vgrasp` measures on its own side (`accuracy` below).
End of input ends it.
"""
import json
import sys

FINGERS = ("thumb", "index", "middle", "ring", "pinky")


def accuracy(bp, m, scenario, state, ctrls, sim_seconds):
    """The figures `vgrasp bench physics` reports for its own physics, measured the same way
    once a control period: the fingertip balls' gaps to the sphere (centre distance less both
    radii; a tip within 1 mm touches it), the most a hinge went past its range, and (contact
    scenario) how far the sphere moved from where it started, and the free swing's energy drift
(`free_swing`). The contact scenario plays the
    control sequences one after another from the closed state without restarting, as vgrasp's
    closed scene does; the random one restarts every episode, as both sides' timed loops do."""
    import mujoco
    import numpy as np

    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, state, bp.STATE_SPEC)
    mujoco.mj_forward(m, d)
    obj = m.geom("object").id
    tips = [m.geom(f"{f}_tip").id for f in FINGERS]
    r = m.geom_size[tips, 0] + m.geom_size[obj, 0]
    hinges = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE and m.jnt_limited[j]]
    adr = m.jnt_qposadr[hinges]
    lo, hi = m.jnt_range[hinges, 0], m.jnt_range[hinges, 1]
    start = d.geom_xpos[obj].copy()
    periods = max(1, round(sim_seconds / (bp.SUBSTEPS * m.opt.timestep)))
    pen_max = pen_sum = tips_sum = limit = 0.0
    for k in range(periods):
        e, t = divmod(k, bp.CTRL_STEPS)
        if scenario == "random" and t == 0 and k > 0:
            mujoco.mj_setState(m, d, state, bp.STATE_SPEC)
        d.ctrl[:] = ctrls[e % bp.NEPS_CTRL, t]
        mujoco.mj_step(m, d, nstep=bp.SUBSTEPS)
        gaps = np.linalg.norm(d.geom_xpos[tips] - d.geom_xpos[obj], axis=1) - r
        deepest = max(0.0, float(-gaps.min()))
        pen_max, pen_sum = max(pen_max, deepest), pen_sum + deepest
        tips_sum += int((gaps <= 1e-3).sum())
        q = d.qpos[adr]
        limit = max(limit, float(np.max(np.maximum(q - hi, lo - q))), 0.0)
    drift = float(np.linalg.norm(d.geom_xpos[obj] - start)) if scenario == "contact" else None
    swing, margin = free_swing(bp)
    return {
        "free_swing_energy_drift_pct": swing,
        "free_swing_limit_margin_deg": margin,
        "max_penetration_mm": 1e3 * pen_max,
        "mean_penetration_mm": 1e3 * pen_sum / periods,
        "max_limit_violation_deg": float(np.degrees(limit)),
        "sphere_drift_mm": None if drift is None else 1e3 * drift,
        "mean_tips_in_contact": tips_sum / periods,
    }


SWING_SECONDS = 1.0


def swing_velocity(j):
    """Joint j's starting velocity in the free swing, rad/s (`swing_velocity` in vgrasp's
    bench.rs: the same on both sides)."""
    return 0.2 if j % 2 == 0 else -0.2


def free_swing(bp):
    """The free-swinging open hand: no gravity, no actuator force, no joint damping, no contact;
    every hinge started at the middle of its range at +-0.2 rad/s. Returns the kinetic energy's
    change over SWING_SECONDS from the end of the first step, in percent, and the closest any
    hinge came to its range's ends, degrees (a swing that reaches them is not free)."""
    import mujoco
    import numpy as np

    m = bp.load()
    m.opt.gravity[:] = 0.0
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    m.opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_ENERGY)
    m.dof_damping[:] = 0.0
    m.actuator_gainprm[:, 0] = 0.0
    m.actuator_biasprm[:, :] = 0.0
    d = mujoco.MjData(m)
    hinges = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE and m.jnt_limited[j]]
    adr, dof = m.jnt_qposadr[hinges], m.jnt_dofadr[hinges]
    lo, hi = m.jnt_range[hinges, 0], m.jnt_range[hinges, 1]
    d.qpos[adr] = 0.5 * (lo + hi)
    d.qvel[dof] = [swing_velocity(j) for j in range(len(hinges))]
    mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    e0 = float(d.energy[1])
    margin = np.inf
    for _ in range(1, round(SWING_SECONDS / m.opt.timestep)):
        mujoco.mj_step(m, d)
        q = d.qpos[adr]
        margin = min(margin, float(np.min(np.minimum(q - lo, hi - q))))
    mujoco.mj_forward(m, d)
    return 100.0 * (float(d.energy[1]) - e0) / e0, float(np.degrees(margin))


def main():
    anchor, scenario = sys.argv[1], sys.argv[2]
    sys.path.insert(0, anchor)
    import bench_physics as bp

    m = bp.load()
    state, ctrls = bp.make_scenario(m, scenario)
    print(json.dumps({"timestep": m.opt.timestep}), flush=True)
    for line in sys.stdin:
        mode, seconds = line.split()
        if mode == "accuracy":
            # an anchor that brings its own measurement is asked for it (the tests' stand-ins)
            measure = getattr(bp, "accuracy", None) or (lambda *a: accuracy(bp, *a))
            print(json.dumps(measure(m, scenario, state, ctrls, float(seconds))), flush=True)
            continue
        if mode == "rollout":
            rate = bp.run_rollout(m, state, ctrls, float(seconds), 64)
        elif mode == "single":
            rate = bp.run_single(m, state, ctrls, float(seconds))
        else:
            raise SystemExit(f"unknown mode {mode!r}")
        print(json.dumps({"steps_per_second": rate}), flush=True)


if __name__ == "__main__":
    main()
