"""MuJoCo's side of `vgrasp bench physics --mujoco DIR`, kept running between measurements.

`vgrasp` embeds this file, runs `PY mujoco_slices.py DIR SCENARIO` and alternates short
measurements of its own physics with MuJoCo's on the same machine, so that load which comes and
goes hits both sides alike. DIR is the anchor folder (`bench_physics.py`, `hand.xml`); the model,
scenario and timed loops are its own (`load`, `make_scenario`, `run_rollout`, `run_single`).

Protocol, one line each way: after loading, this prints `{"timestep": dt}`; then for every input
line `rollout SECONDS` or `single SECONDS` it runs that loop for that long and prints
`{"steps_per_second": rate}`. End of input ends it.
"""
import json
import sys


def main():
    anchor, scenario = sys.argv[1], sys.argv[2]
    sys.path.insert(0, anchor)
    import bench_physics as bp

    m = bp.load()
    state, ctrls = bp.make_scenario(m, scenario)
    print(json.dumps({"timestep": m.opt.timestep}), flush=True)
    for line in sys.stdin:
        mode, seconds = line.split()
        if mode == "rollout":
            rate = bp.run_rollout(m, state, ctrls, float(seconds), 64)
        elif mode == "single":
            rate = bp.run_single(m, state, ctrls, float(seconds))
        else:
            raise SystemExit(f"unknown mode {mode!r}")
        print(json.dumps({"steps_per_second": rate}), flush=True)


if __name__ == "__main__":
    main()
