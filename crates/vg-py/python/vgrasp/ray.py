"""The paper's experiment on a Ray cluster: its training runs as Ray tasks.

    python -m vgrasp.ray experiment [--address HOST:PORT] -- [vgrasp experiment paper options]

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
from typing import Any

__all__ = ["experiment", "find_vgrasp", "main", "train_remote"]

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


def _train_task(vgrasp: str, argv: list[str], inputs: dict[str, bytes]) -> dict[str, Any]:
    """Runs ``vgrasp train`` on this node and returns the run folder's files."""
    import ray

    t0 = time.perf_counter()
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
        files = {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    return {
        "files": files,
        "sha256": {k: _sha256(v) for k, v in files.items()},
        "seconds": time.perf_counter() - t0,
        "node": ray.util.get_node_ip_address(),
        "pid": os.getpid(),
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
    try:
        task = train_remote(max_retries)
        pending = {}
        for run in plan["runs"]:
            argv = run["train_argv"]
            inputs = {f: Path(argv[argv.index(f) + 1]).read_bytes() for f in _FILE_OPTIONS if f in argv}
            ref = task.options(name=f"vgrasp-train-{run['label']}").remote(vg, argv, inputs)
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
            }
            log(
                f"[vgrasp.ray] {run['label']} trained on {result['node']} in {result['seconds']:.1f} s "
                f"({len(done)}/{len(plan['runs'])}); policy sha256 {done[run['label']]['sha256']['policy.json'][:12]}"
            )
    finally:
        ray.shutdown()
    proc = subprocess.run([vg, "experiment", "paper", "--reuse", *paper_args])
    if proc.returncode != 0:
        raise RuntimeError(f"vgrasp experiment paper --reuse failed ({proc.returncode})")
    return {"plan": plan, "runs": done}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m vgrasp.ray", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser("experiment", help="vgrasp experiment paper with its training runs on Ray")
    e.add_argument("--address", help="a running cluster (HOST:PORT); default: a local Ray on 127.0.0.1")
    e.add_argument("--vgrasp", help="the vgrasp binary, at the same path on every node")
    e.add_argument("--max-retries", type=int, default=3, help="retries of a task whose worker dies")
    e.add_argument("--num-cpus", type=int, help="CPUs of the local Ray (default: all)")
    e.add_argument("--summary", help="write the runs' nodes, times and digests here (JSON)")
    e.add_argument("paper_args", nargs=argparse.REMAINDER, help="-- then vgrasp experiment paper's options")
    a = p.parse_args(argv)
    rest = a.paper_args[1:] if a.paper_args[:1] == ["--"] else a.paper_args
    try:
        summary = experiment(
            rest, address=a.address, vgrasp=a.vgrasp, max_retries=a.max_retries, num_cpus=a.num_cpus
        )
    except (FileNotFoundError, ValueError, RuntimeError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    if a.summary:
        Path(a.summary).write_text(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
