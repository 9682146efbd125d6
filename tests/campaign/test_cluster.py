"""A campaign on a two-node Ray cluster on 127.0.0.1 with a worker killed mid-task: every task
has exactly one result, and the results equal a local run's (all but the machine columns)."""

import contextlib
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil
import pyarrow.parquet as pq
import pytest

from stealth_onboard.campaign.store import ResultStore
from stealth_onboard.campaign.tasks import WALL_COLUMNS, make_tasks
from stealth_onboard.layouts import generate, write_layouts

pytestmark = pytest.mark.sil

NODES = Path(__file__).with_name("_raynodes.py")
CLI = [sys.executable, "-m", "stealth_onboard.cli"]
BUDGET = "improved-astar=30,sas=3000"  # small work budgets: a task takes 0.1-2 s here


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ours(tmp: str) -> list[psutil.Process]:
    """The Ray processes of this test's nodes (their command lines name its temp dir) and
    their children (workers rename themselves ``ray::...``)."""
    found: dict[int, psutil.Process] = {}
    for p in psutil.process_iter(["cmdline"]):
        try:
            if any(tmp in a for a in (p.info["cmdline"] or [])):
                found[p.pid] = p
                for c in p.children(recursive=True):
                    found[c.pid] = c
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
    found.pop(os.getpid(), None)
    return list(found.values())


def _stop(tmp: str) -> None:
    procs = _ours(tmp)
    for p in procs:
        with contextlib.suppress(psutil.NoSuchProcess):
            p.terminate()
    _, alive = psutil.wait_procs(procs, timeout=10)
    for p in alive:
        with contextlib.suppress(psutil.NoSuchProcess):
            p.kill()
    psutil.wait_procs(alive, timeout=5)


def _task_worker(tmp: str) -> psutil.Process | None:
    """A worker process of our raylets now running a campaign task."""
    for raylet in (p for p in _ours(tmp) if p.name() == "raylet"):
        try:
            for c in raylet.children(recursive=True):
                if (c.cmdline() or [""])[0].startswith("ray::run_task"):
                    return c
        except psutil.NoSuchProcess:
            continue
    return None


@pytest.fixture
def cluster():
    tmp = tempfile.mkdtemp(prefix="rt", dir="/tmp")  # Ray's socket paths must stay short
    env = dict(os.environ, RAY_TMPDIR=tmp, RAY_USAGE_STATS_ENABLED="0")
    env.pop("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", None)  # a worker node needs clusters on
    port = _free_port()
    try:
        subprocess.run([sys.executable, str(NODES), "start", "--head",
                        "--node-ip-address=127.0.0.1", f"--port={port}", "--num-cpus=1",
                        "--include-dashboard=false", f"--temp-dir={tmp}",
                        "--disable-usage-stats"], env=env, check=True, timeout=120,
                       capture_output=True)
        subprocess.run([sys.executable, str(NODES), "start", f"--address=127.0.0.1:{port}",
                        "--node-ip-address=127.0.0.1", "--num-cpus=1"], env=env, check=True,
                       timeout=120, capture_output=True)
        yield f"127.0.0.1:{port}", tmp, env
    finally:
        _stop(tmp)


def test_cluster_run_with_a_killed_worker_equals_a_local_run(tmp_path, cluster):
    address, tmp, env = cluster
    layouts = tmp_path / "layouts"
    write_layouts(layouts, generate("paper", 3, seed=4))
    common = [str(layouts), "--algorithms", "improved-astar,sas", "--budget", BUDGET,
              "--deadline", "600"]
    out = tmp_path / "cluster.parquet"
    run = subprocess.Popen([*CLI, "campaign", *common, "--address", address, "--out", str(out)],
                           env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    killed = None
    try:
        t_end = time.monotonic() + 120
        while killed is None and run.poll() is None and time.monotonic() < t_end:
            w = _task_worker(tmp)
            if w is not None:
                w.send_signal(signal.SIGKILL)
                killed = w.pid
            time.sleep(0.05)
        _, stderr = run.communicate(timeout=240)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    assert killed is not None, "no worker was seen running a task"
    assert run.returncode == 0, stderr
    assert not psutil.pid_exists(killed) or psutil.Process(killed).status() == "zombie"

    keys = {t.key for t in make_tasks([layouts], ["improved-astar", "sas"],
                                      budgets={"improved-astar": 30, "sas": 3000})}
    assert len(keys) == 12
    table = pq.read_table(out)
    assert table.num_rows == 12
    assert sorted(table.column("task_key").to_pylist()) == sorted(keys)
    cluster_rows = {r["task_key"]: r for r in table.to_pylist()}
    assert {r["status"] for r in cluster_rows.values()} == {"ok"}, [
        r["error"] for r in cluster_rows.values() if r["error"]]

    local = tmp_path / "local.parquet"
    done = subprocess.run([*CLI, "campaign", *common, "--workers", "1", "--out", str(local)],
                          capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr
    local_rows = {r["task_key"]: r for r in pq.read_table(local).to_pylist()}
    assert local_rows.keys() == cluster_rows.keys()
    for k, a in cluster_rows.items():
        b = local_rows[k]
        same = {c: a[c] for c in a if c not in WALL_COLUMNS}
        assert same == {c: b[c] for c in b if c not in WALL_COLUMNS}, k

    # the same command again: everything is there, nothing runs and nothing is written
    parts = sorted(local.iterdir())
    again = subprocess.run([*CLI, "campaign", *common, "--workers", "1", "--out", str(local)],
                           capture_output=True, text=True, timeout=120)
    assert again.returncode == 0, again.stderr
    assert "12/12 done (12 from before)" in again.stderr
    assert sorted(local.iterdir()) == parts
    assert ResultStore(local).read().num_rows == 12
