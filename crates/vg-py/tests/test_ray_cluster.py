"""vgrasp.ray on a real local Ray cluster of two nodes: ``experiment paper``'s training runs as
Ray tasks, then the same with one worker killed mid-run (Ray retries its task).

The cluster is started with ``ray start`` (a head and a second node, one CPU each) inside a
network namespace with only the loopback interface (``loopback.py``), with token authentication
and a random token, its files in a short temporary folder, and stopped at the end; the test
checks that every port it listens on is a loopback one.
"""

from __future__ import annotations

import hashlib
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from pathlib import Path

import pytest
from loopback import loopback_only

ROOT = Path(__file__).resolve().parents[3]
RAY_BIN = ROOT / ".venv-ray" / "bin"


def need(path: Path, what: str) -> Path:
    if not path.is_file():
        if os.environ.get("CI"):
            pytest.fail(f"{path} is missing ({what})")
        pytest.skip(f"{path} is missing ({what})")
    return path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def cluster():
    python = need(RAY_BIN / "python", "scripts/setup.sh makes .venv-ray")
    vgrasp_bin = Path(os.environ.get("VGRASP_BIN", ROOT / "target" / "debug" / "vgrasp"))
    need(vgrasp_bin, "cargo test builds it; or set VGRASP_BIN")
    tmp = tempfile.mkdtemp(prefix="vgr-", dir="/tmp")
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    env.update(TMPDIR=tmp, RAY_AUTH_MODE="token", RAY_AUTH_TOKEN=secrets.token_hex(32))
    port = free_port()
    address = f"127.0.0.1:{port}"
    ray = str(RAY_BIN / "ray")
    with loopback_only() as netns:

        def run(*args, timeout=120):
            return subprocess.run([*netns, ray, *args], env=env, capture_output=True, text=True, timeout=timeout)

        try:
            head = run("start", "--head", "--node-ip-address", "127.0.0.1", "--port", str(port), "--num-cpus",
                       "1", "--include-dashboard=false", "--disable-usage-stats", "--temp-dir", f"{tmp}/ray")
            assert head.returncode == 0, head.stderr[-3000:]
            node = run("start", "--address", address, "--node-ip-address", "127.0.0.1", "--num-cpus", "1",
                       "--disable-usage-stats")
            assert node.returncode == 0, node.stderr[-3000:]
            yield {"python": str(python), "vgrasp": str(vgrasp_bin), "env": env, "address": address,
                   "tmp": Path(tmp), "netns": netns}
        finally:
            run("stop", "--force", timeout=60)
            shutil.rmtree(tmp, ignore_errors=True)


def test_the_cluster_listens_on_loopback_only(cluster):
    if not cluster["netns"]:
        pytest.skip("not root: no loopback-only namespace here (CI makes one)")
    ss = subprocess.run([*cluster["netns"], "ss", "-ltnH"], capture_output=True, text=True, check=True).stdout
    ports = [line.split()[3] for line in ss.splitlines() if line.strip()]
    assert ports, ss
    assert all(p.startswith(("127.0.0.1:", "[::ffff:127.0.0.1]:", "[::1]:")) for p in ports), ports


def experiment(cluster, out: Path, steps: int) -> subprocess.Popen:
    summary = out.with_suffix(".summary.json")
    return subprocess.Popen(
        [*cluster["netns"], cluster["python"], "-m", "vgrasp.ray", "experiment", "--address", cluster["address"],
         "--vgrasp", cluster["vgrasp"], "--summary", str(summary), "--",
         "--no-ablation", "--more-seeds", "2", "--steps", str(steps), "--episodes", "1", "--out", str(out)],
        env=cluster["env"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )


def check_runs(out: Path) -> dict:
    summary = json.loads(out.with_suffix(".summary.json").read_text())
    assert sorted(summary["runs"]) == ["ours", "ours-s2"]
    for label, r in summary["runs"].items():
        folder = out / "runs" / label
        for name in ("policy.json", "checkpoint.json"):
            assert hashlib.sha256((folder / name).read_bytes()).hexdigest() == r["sha256"][name]
        assert (folder / "metrics.csv").is_file()
    md = (out / "results.md").read_text()
    assert "Table 3" in md and "Table 4" in md
    return summary


def test_two_trials_on_a_two_node_cluster(cluster):
    out = cluster["tmp"] / "exp"
    p = experiment(cluster, out, steps=1000)
    log, _ = p.communicate(timeout=400)
    print(log)  # shown with pytest -s
    assert p.returncode == 0, log[-4000:]
    assert "2 training runs handed to Ray (2 CPUs)" in log, log[-2000:]
    check_runs(out)


def task_workers() -> list[int]:
    """Ray worker processes running a vgrasp training task (their title names the task)."""
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ")
            except OSError:
                continue
            if cmd.startswith(b"ray::vgrasp-train-"):
                pids.append(int(d.name))
    return pids


def test_a_killed_worker_s_task_is_retried_and_the_experiment_finishes(cluster):
    out = cluster["tmp"] / "killed"
    p = experiment(cluster, out, steps=40_000)
    deadline = time.monotonic() + 120
    victim = None
    while victim is None and time.monotonic() < deadline and p.poll() is None:
        pids = task_workers()
        if pids:
            victim = pids[0]
            # the worker and the training it runs, at once, as a machine failure would
            for child in subprocess.run(["pgrep", "-P", str(victim)], capture_output=True, text=True).stdout.split():
                os.kill(int(child), signal.SIGKILL)
            os.kill(victim, signal.SIGKILL)
        time.sleep(0.05)
    assert victim is not None, "no training task seen running"
    log, _ = p.communicate(timeout=600)
    print(f"killed worker {victim}\n{log}")  # shown with pytest -s
    assert p.returncode == 0, log[-4000:]
    summary = check_runs(out)
    # the killed task was run again by another worker process
    assert victim not in [r["pid"] for r in summary["runs"].values()]


def test_a_sweep_of_one_setting_is_ranked_by_validation(cluster):
    out = cluster["tmp"] / "sweep"
    proc = subprocess.run(
        [*cluster["netns"], cluster["python"], "-m", "vgrasp.ray", "sweep", "--address", cluster["address"],
         "--vgrasp", cluster["vgrasp"], "--key", "ppo.learning-rate", "--values", "1e-4", "3e-4", "--seeds", "1",
         "--episodes", "1", "--out", str(out), "--", "--steps", "1000"],
        env=cluster["env"], capture_output=True, text=True, timeout=400,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    result = json.loads((out / "sweep.json").read_text())
    ranked = result["ranked"]
    assert sorted(r["value"] for r in ranked) == ["1e-4", "3e-4"]
    keys = [(-r["hold"], -r["grasp_rate"], float("inf") if r["eta"] is None else r["eta"]) for r in ranked]
    assert keys == sorted(keys)
    for label in ("1e-4-s1", "3e-4-s1"):
        cfg = (out / "runs" / label / "config.toml").read_text()
        assert f"learning-rate = {float(label.split('-s')[0])}" in cfg, cfg
        assert len(result["runs"][label]["validation"]["per_lambda"]) == 6
    md = (out / "sweep.md").read_text()
    assert "| 1 |" in md and "| 2 |" in md


def test_a_sweep_of_an_unknown_setting_fails_before_any_task(cluster, tmp_path):
    proc = subprocess.run(
        [*cluster["netns"], cluster["python"], "-m", "vgrasp.ray", "sweep", "--address", cluster["address"],
         "--vgrasp", cluster["vgrasp"], "--key", "ppo.lerning-rate", "--values", "1", "--seeds", "1", "--out", str(tmp_path / "s")],
        env=cluster["env"], capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 1
    assert "--set ppo.lerning-rate: no such setting" in proc.stderr, proc.stderr
    assert not (tmp_path / "s" / "sweep.md").exists()


def test_vgrasp_experiment_paper_ray_runs_the_same_on_the_cluster(cluster):
    out = cluster["tmp"] / "cli"
    proc = subprocess.run(
        [*cluster["netns"], cluster["vgrasp"], "experiment", "paper", "--ray", cluster["address"], "--no-ablation", "--steps",
         "1000", "--episodes", "1", "--out", str(out)],
        env=cluster["env"], capture_output=True, text=True, timeout=400,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "1 training runs handed to Ray" in proc.stdout + proc.stderr
    assert (out / "runs" / "ours" / "policy.json").is_file()
    assert "Table 3" in (out / "results.md").read_text()
