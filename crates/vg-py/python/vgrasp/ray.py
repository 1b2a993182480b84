"""The paper's experiment and settings sweeps on a Ray cluster: training runs as Ray tasks.

    python -m vgrasp.ray experiment [--address HOST:PORT] -- [vgrasp experiment paper options]
    python -m vgrasp.ray sweep --key ppo.learning-rate --values 1e-4 3e-4 --seeds 1 2 3 \\
        --out sweeps/lr -- [vgrasp train options]

``vgrasp experiment paper`` trains independent runs (the ablation's modes, the seeds of
``ours``) and then evaluates them. Here the driver asks it for that list (``--plan``), hands each
run to Ray as a task, and evaluates the finished runs with the same command (``--reuse``), so
``results.md`` is the one the local command writes. Each task:

- runs the ``vgrasp train`` command line the plan gives, in a temporary folder on its node, with
  the settings file and reference motion sent along (no shared storage is needed);
- returns the run folder's files with their sha256, which the driver checks before it writes the
  folder (atomically: a temporary name, then a rename);
- is retried by Ray (``max_retries``) when its worker dies.

The ``vgrasp`` binary must be at the same path on every node (``--vgrasp``, else ``VGRASP_BIN``,
else ``vgrasp`` on ``PATH``), with this package importable beside Ray.

A Ray cluster runs code for anyone who can reach its head's port. Ray 2.60 listens on every
interface and advertises the machine's address even when given 127.0.0.1, so keep a cluster on
a private network, with token authentication (``RAY_AUTH_MODE=token`` and a random
``RAY_AUTH_TOKEN`` on every node and the driver) and, across untrusted links, Ray's TLS
settings. A local Ray started here keeps its dashboard off.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from statistics import fmean, pstdev
from typing import Any

from vgrasp.validation import LAMBDAS, SEED, rank_key, validate

__all__ = ["experiment", "find_vgrasp", "main", "sweep", "train_remote"]

# options of `vgrasp train` whose value is a file the task needs on its own node
_FILE_OPTIONS = ("--config", "--reference")


def find_vgrasp(given: str | None = None) -> str:
    """The ``vgrasp`` binary: ``given``, else ``VGRASP_BIN``, else ``vgrasp`` on ``PATH``."""
    cand = given or os.environ.get("VGRASP_BIN") or shutil.which("vgrasp")
    if not cand or not Path(cand).is_file():
        raise FileNotFoundError(
            f"no vgrasp binary ({cand or 'none on PATH'}): pass --vgrasp PATH or set VGRASP_BIN"
        )
    return str(Path(cand).resolve())


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _train_task(
    vgrasp: str, argv: list[str], inputs: dict[str, bytes], validate_episodes: int | None = None
) -> dict[str, Any]:
    """Runs ``vgrasp train`` on this node (then the validation, when asked) and returns the run
    folder's files."""
    import ray

    t0 = time.perf_counter()
    validation = None
    with tempfile.TemporaryDirectory(prefix="vgrasp-task-") as tmp:
        tmp_path = Path(tmp)
        argv = list(argv)
        for flag, data in inputs.items():
            local = tmp_path / ("input" + flag.replace("-", "_") + Path(argv[argv.index(flag) + 1]).suffix)
            local.write_bytes(data)
            argv[argv.index(flag) + 1] = str(local)
        out = tmp_path / "run"
        argv[argv.index("--out") + 1] = str(out)
        proc = subprocess.run([vgrasp, *argv, "--quiet"], capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"vgrasp {' '.join(argv)} failed ({proc.returncode}):\n{proc.stderr[-4000:]}")
        if validate_episodes:
            validation = validate(vgrasp, out, validate_episodes)
        files = {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    return {
        "files": files,
        "sha256": {k: _sha256(v) for k, v in files.items()},
        "seconds": time.perf_counter() - t0,
        "node": ray.util.get_node_ip_address(),
        "pid": os.getpid(),
        "validation": validation,
    }


def train_remote(max_retries: int = 3):
    """The Ray task that trains one run (retried ``max_retries`` times if its worker dies)."""
    import ray

    return ray.remote(num_cpus=1, max_retries=max_retries)(_train_task)


def _write_run(runs_dir: Path, label: str, result: dict[str, Any]) -> Path:
    """Checks a task's files against their sha256 and writes them as ``runs_dir/label``."""
    files, sums = result["files"], result["sha256"]
    for need in ("policy.json", "checkpoint.json"):
        if need not in files:
            raise RuntimeError(f"run {label}: the task returned no {need} (files: {sorted(files)})")
    for name, data in files.items():
        if _sha256(data) != sums.get(name):
            raise RuntimeError(f"run {label}: {name} does not match the sha256 its task reported")
    dest = runs_dir / label
    tmp = runs_dir / f".{label}.tmp{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    for name, data in files.items():
        p = tmp / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
    old = runs_dir / f".{label}.old{os.getpid()}"
    if dest.exists():
        dest.rename(old)
    tmp.rename(dest)
    shutil.rmtree(old, ignore_errors=True)
    return dest


def _init_ray(address: str | None, num_cpus: int | None) -> None:
    import ray

    if address:
        ray.init(address=address, log_to_driver=False)
    else:
        ray.init(
            address="local",
            _node_ip_address="127.0.0.1",
            include_dashboard=False,
            num_cpus=num_cpus,
            log_to_driver=False,
        )


def _inputs(argv: list[str]) -> dict[str, bytes]:
    """The files a train command line names, read here to be sent with its task."""
    out = {}
    for f in _FILE_OPTIONS:
        if f in argv:
            path = Path(argv[argv.index(f) + 1])
            try:
                out[f] = path.read_bytes()
            except OSError as e:
                raise FileNotFoundError(f"{f} {path}: {e.strerror or e}") from e
    return out


def _run_all(
    runs: list[dict[str, Any]], vg: str, runs_dir: Path, max_retries: int, validate_episodes: int | None, log
) -> dict[str, dict[str, Any]]:
    """Hands each run (``label`` and ``train_argv``) to Ray and writes the finished folders."""
    import ray

    task = train_remote(max_retries)
    pending = {}
    for run in runs:
        argv = run["train_argv"]
        ref = task.options(name=f"vgrasp-train-{run['label']}").remote(vg, argv, _inputs(argv), validate_episodes)
        pending[ref] = run
    log(f"[vgrasp.ray] {len(pending)} training runs handed to Ray ({ray.cluster_resources().get('CPU', 0):.0f} CPUs)")
    done: dict[str, dict[str, Any]] = {}
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        run = pending.pop(ready[0])
        result = ray.get(ready[0])
        dest = _write_run(runs_dir, run["label"], result)
        done[run["label"]] = {
            "node": result["node"],
            "pid": result["pid"],
            "seconds": result["seconds"],
            "sha256": {k: result["sha256"][k] for k in ("policy.json", "checkpoint.json")},
            "folder": str(dest),
            "validation": result["validation"],
        }
        log(
            f"[vgrasp.ray] {run['label']} trained on {result['node']} in {result['seconds']:.1f} s "
            f"({len(done)}/{len(runs)}); policy sha256 {done[run['label']]['sha256']['policy.json'][:12]}"
        )
    return done


def experiment(
    paper_args: list[str],
    *,
    address: str | None = None,
    vgrasp: str | None = None,
    max_retries: int = 3,
    num_cpus: int | None = None,
    log=print,
) -> dict[str, Any]:
    """Trains the runs of ``vgrasp experiment paper PAPER_ARGS`` as Ray tasks, then evaluates
    them with ``--reuse``. Returns the plan and each run's node, time and file digests."""
    import ray

    vg = find_vgrasp(vgrasp)
    if "--out" not in paper_args:
        raise ValueError("paper_args: give --out (the same folder the evaluation writes to)")
    proc = subprocess.run([vg, "experiment", "paper", "--plan", *paper_args], capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"vgrasp experiment paper --plan failed:\n{proc.stderr[-4000:]}")
    plan = json.loads(proc.stdout)
    runs_dir = Path(plan["runs_dir"])
    runs_dir.mkdir(parents=True, exist_ok=True)
    _init_ray(address, num_cpus)
    try:
        done = _run_all(plan["runs"], vg, runs_dir, max_retries, None, log)
    finally:
        ray.shutdown()
    proc = subprocess.run([vg, "experiment", "paper", "--reuse", *paper_args])
    if proc.returncode != 0:
        raise RuntimeError(f"vgrasp experiment paper --reuse failed ({proc.returncode})")
    return {"plan": plan, "runs": done}


def _value_label(value: str) -> str:
    return "".join(c if c.isalnum() or c in ".-" else "_" for c in value).strip("_") or "value"


def sweep(
    key: str,
    values: list[str],
    seeds: list[int],
    out: str | os.PathLike[str],
    *,
    train_args: list[str] = (),
    episodes: int = 10,
    address: str | None = None,
    vgrasp: str | None = None,
    max_retries: int = 3,
    num_cpus: int | None = None,
    log=print,
) -> dict[str, Any]:
    """Trains one run per value of the setting ``key`` (``vgrasp train --set KEY=VALUE``) and
    seed, as Ray tasks, validates each (hold, grasp rate and η over λ 0.5-1.0 on the validation
    episodes, never a report's) and writes ``OUT/sweep.md`` and ``OUT/sweep.json``: the values
    ranked by the mean over seeds, as scripts/select_policy.sh ranks runs."""
    import ray

    if not values or not seeds:
        raise ValueError("values and seeds: give at least one of each")
    for bad in ("--set", "--seed", "--out"):
        if bad in train_args:
            raise ValueError(f"train_args: {bad} is the sweep's own")
    vg = find_vgrasp(vgrasp)
    out = Path(out)
    runs_dir = out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    runs = []
    for v in values:
        for s in seeds:
            label = f"{_value_label(v)}-s{s}"
            argv = ["train", *train_args, "--set", f"{key}={v}", "--seed", str(s), "--out", str(runs_dir / label)]
            runs.append({"label": label, "value": v, "seed": s, "train_argv": argv})
    # a bad key or value fails here, before any task
    config = ["--config", train_args[train_args.index("--config") + 1]] if "--config" in train_args else []
    for v in values:
        check = subprocess.run([vg, "config", "show", *config, "--set", f"{key}={v}"], capture_output=True, text=True)
        if check.returncode != 0:
            raise ValueError(check.stderr.strip().removeprefix("error: "))
    _init_ray(address, num_cpus)
    try:
        done = _run_all(runs, vg, runs_dir, max_retries, episodes, log)
    finally:
        ray.shutdown()
    rows = []
    for v in values:
        trials = [done[r["label"]]["validation"] for r in runs if r["value"] == v]
        etas = [t["eta"] for t in trials if t["eta"] is not None]
        holds = [t["hold"] for t in trials]
        rows.append({
            "value": v,
            "seeds": seeds,
            "hold": fmean(holds),
            "hold_std": pstdev(holds),
            "grasp_rate": fmean(t["grasp_rate"] for t in trials),
            "eta": fmean(etas) if etas else None,
            "eta_std": pstdev(etas) if etas else None,
            "train_seconds": fmean(done[r["label"]]["seconds"] for r in runs if r["value"] == v),
        })
    rows.sort(key=rank_key)
    pct = lambda x: "–" if x is None else f"{100 * x:.1f}%"  # noqa: E731
    md = [
        f"# Sweep of `{key}` over seeds {', '.join(map(str, seeds))}",
        "",
        f"Validation: hold, grasp rate and η over λ {LAMBDAS[0]}-{LAMBDAS[-1]}, "
        f"{episodes} episodes each from seed {SEED} (never a report's episodes); ranked by hold, "
        "then grasp rate, then η (scripts/select_policy.sh's rule), on the mean over seeds. "
        "Train time includes the validation.",
        "",
        "| rank | value | hold | grasp rate | η | train + validation, s |",
        "|---|---|---|---|---|---|",
    ]
    for i, r in enumerate(rows, 1):
        eta = pct(r["eta"]) if r["eta"] is None else f"{100 * r['eta']:.2f} ± {100 * r['eta_std']:.2f}%"
        md.append(
            f"| {i} | `{r['value']}` | {pct(r['hold'])} ± {100 * r['hold_std']:.1f} | {pct(r['grasp_rate'])} | {eta} "
            f"| {r['train_seconds']:.0f} |"
        )
    result = {"key": key, "values": values, "seeds": seeds, "ranked": rows, "runs": done}
    tmp = out / f".sweep.json.tmp{os.getpid()}"
    tmp.write_text(json.dumps(result, indent=2))
    os.replace(tmp, out / "sweep.json")
    tmp = out / f".sweep.md.tmp{os.getpid()}"
    tmp.write_text("\n".join(md) + "\n")
    os.replace(tmp, out / "sweep.md")
    log(f"[vgrasp.ray] wrote {out / 'sweep.md'} and sweep.json; best value {rows[0]['value']}")
    return result


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m vgrasp.ray", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)

    def common(q: argparse.ArgumentParser) -> None:
        q.add_argument("--address", help="a running cluster (HOST:PORT); default: a local Ray on 127.0.0.1")
        q.add_argument("--vgrasp", help="the vgrasp binary, at the same path on every node")
        q.add_argument("--max-retries", type=int, default=3, help="retries of a task whose worker dies")
        q.add_argument("--num-cpus", type=int, help="CPUs of the local Ray (default: all)")

    e = sub.add_parser("experiment", help="vgrasp experiment paper with its training runs on Ray")
    common(e)
    e.add_argument("--summary", help="write the runs' nodes, times and digests here (JSON)")
    e.add_argument("rest", nargs=argparse.REMAINDER, help="-- then vgrasp experiment paper's options")
    w = sub.add_parser("sweep", help="one setting over values and seeds, ranked by validation")
    common(w)
    w.add_argument("--key", required=True, help="the setting's dotted key (vgrasp config show), e.g. ppo.learning-rate")
    w.add_argument("--values", required=True, nargs="+", help="TOML values, e.g. 1e-4 3e-4 or '[0.5,0.8]'")
    w.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3], help="training seeds (default 1 2 3)")
    w.add_argument("--episodes", type=int, default=10, help="validation episodes per size (default 10)")
    w.add_argument("--out", required=True, help="folder for runs/, sweep.md and sweep.json")
    w.add_argument("rest", nargs=argparse.REMAINDER, help="-- then vgrasp train's options (--config, --steps, ...)")
    a = p.parse_args(argv)
    rest = a.rest[1:] if a.rest[:1] == ["--"] else a.rest
    opts = dict(address=a.address, vgrasp=a.vgrasp, max_retries=a.max_retries, num_cpus=a.num_cpus)
    try:
        if a.command == "experiment":
            summary = experiment(rest, **opts)
            if a.summary:
                Path(a.summary).write_text(json.dumps(summary, indent=2))
        else:
            sweep(a.key, a.values, a.seeds, a.out, train_args=rest, episodes=a.episodes, **opts)
    except (FileNotFoundError, ValueError, RuntimeError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
