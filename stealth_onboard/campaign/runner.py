"""Run campaign tasks on Ray: a local instance started and stopped here, or a cluster.

:func:`run_tasks` skips the tasks that have a row in the store made by the same code version
(resume; ``any_version``: of any version), keeps at most one task per CPU of the cluster in
flight, and writes rows to the store as they come (a
flush at least every ``flush_s`` seconds). A task whose worker was lost (killed, out of
memory, its node gone) is retried by Ray (``max_retries``) and then, if Ray gives up, by this
loop up to ``lost_retries`` times; after that it is recorded ``status="error"``. A task's own
exception never reaches here: :func:`~.tasks.run_task` records it in its row.

Local Ray binds to 127.0.0.1 only. ``address`` connects to a running cluster (its nodes must
have this project installed in the same environment: docs/campaigns.md).
"""

from __future__ import annotations

import logging
import math
import os
import sys
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from .store import ResultStore
from .tasks import Task, base_row, run_task, task_version

RAY_RETRIES = 3  # Ray's own retries of a task whose worker process died
LOST_RETRIES = 2  # then this loop's resubmissions, before the task is recorded as an error
OBJECT_STORE_BYTES = 256 * 1024**2  # local instance: rows are small
_CLUSTERS_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"  # ray_constants.ENABLE_RAY_CLUSTERS_ENV_VAR


@dataclass
class Progress:
    """What the progress line shows."""

    total: int  # tasks of this campaign
    skipped: int  # already in the store
    done: int = 0  # finished in this run (any status)
    failed: int = 0  # status error
    deadline: int = 0  # status deadline
    running: int = 0
    lost: int = 0  # resubmissions after a lost worker
    other_version: int = 0  # rows whose worker ran another code version than this process
    t0: float = field(default_factory=time.monotonic)

    @property
    def todo(self) -> int:
        return self.total - self.skipped

    def line(self) -> str:
        el = time.monotonic() - self.t0
        rate = self.done / el if el > 0 else 0.0
        left = self.todo - self.done
        eta = _hms(left / rate) if rate > 0 else "?"
        extra = f", {self.lost} resubmitted after a lost worker" if self.lost else ""
        if self.other_version:
            extra += (f", {self.other_version} from workers of another code version (not "
                      "reused on resume: install the same code on every node)")
        return (f"campaign: {self.skipped + self.done}/{self.total} done "
                f"({self.skipped} from before), {self.running} running, {self.failed} failed, "
                f"{self.deadline} past deadline{extra}; {rate * 60:.1f} tasks/min, "
                f"{_hms(el)} elapsed, {eta} left")


def _hms(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = round(s)
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def _lost_errors():
    import ray.exceptions as rx

    names = ("WorkerCrashedError", "NodeDiedError", "LocalRayletDiedError", "ObjectLostError",
             "OwnerDiedError", "ObjectFetchTimedOutError", "ObjectReconstructionFailedError",
             "OutOfMemoryError", "TaskUnschedulableError", "RaySystemError")
    return tuple(getattr(rx, n) for n in names if hasattr(rx, n))


def _is_loopback(address: str) -> bool:
    host = address.rpartition(":")[0].strip("[]")
    return host in ("localhost", "::1") or host.startswith("127.")


def start_ray(workers: int | None = None, address: str | None = None) -> None:
    """``ray.init`` for a local instance of ``workers`` CPUs (default: all cores) on
    127.0.0.1, or a connection to the cluster at ``address``."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    loopback = not address or _is_loopback(address)
    saved = os.environ.get(_CLUSTERS_ENV)
    if loopback:
        # Ray turns a node address of 127.0.0.1 into this machine's address unless it
        # believes clusters are off. A local instance has no other nodes (it then binds to
        # the loopback interface only), and a head at 127.0.0.1 is reachable only there.
        # Set for the processes ray.init starts, then restored for anything started later.
        os.environ[_CLUSTERS_ENV] = "0"
    from ray._private import ray_constants

    clusters = ray_constants.ENABLE_RAY_CLUSTER
    try:
        if loopback:
            ray_constants.ENABLE_RAY_CLUSTER = False  # read at call time (ray imported before)
        _init(address, workers)
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = clusters  # once up, the node's address is known
        if saved is None:
            os.environ.pop(_CLUSTERS_ENV, None)
        else:
            os.environ[_CLUSTERS_ENV] = saved


def _init(address, workers) -> None:
    import ray

    common = dict(logging_level=logging.WARNING, log_to_driver=False,
                  configure_logging=True)
    if address:
        ray.init(address=address, **common)
    else:
        # "local": always a new instance (with no address Ray would join any instance it
        # finds running on this machine)
        ray.init(address="local", num_cpus=workers or os.cpu_count() or 1,
                 include_dashboard=False,
                 _node_ip_address="127.0.0.1", object_store_memory=OBJECT_STORE_BYTES,
                 **common)


def run_tasks(tasks: list[Task], store: ResultStore, *, workers: int | None = None,
              address: str | None = None, flush_s: float = 2.0, progress_s: float | None = None,
              out=None, on_row: Callable[[dict], None] | None = None,
              any_version: bool = False) -> Progress:
    """Run what is not in ``store`` yet; see the module docstring. Progress lines go to
    ``out`` (default stderr): rewritten in place on a terminal, else one every
    ``progress_s`` (default 10 s). Ray is started only when something is left to do."""
    out = sys.stderr if out is None else out
    tty = hasattr(out, "isatty") and out.isatty()
    progress_s = (0.5 if tty else 10.0) if progress_s is None else progress_s
    stored = store.key_versions()

    def reusable(t: Task) -> bool:
        have = stored.get(t.key, ())
        return bool(have) if any_version else task_version(t) in have

    todo = deque(t for t in tasks if not reusable(t))
    prog = Progress(total=len(tasks), skipped=len(tasks) - len(todo))
    stale = sum(t.key in stored for t in todo)
    if stale:
        print(f"campaign: {stale} task(s) have rows of another code version only: run again "
              "(--resume-any-version reuses such rows)", file=out, flush=True)
    if not todo:
        print(f"campaign: {prog.total}/{prog.total} done ({prog.skipped} from before): "
              "nothing left to run", file=out, flush=True)
        return prog

    def show(final=False):
        end = "\n" if (final or not tty) else "\r"
        print(prog.line() + ("\033[K" if tty else ""), end=end, file=out, flush=True)

    import ray

    start_ray(workers, address)
    prog.t0 = time.monotonic()  # the rate counts work, not Ray's start
    buffer: list[dict] = []
    try:
        remote = ray.remote(num_cpus=1, max_retries=RAY_RETRIES)(run_task)
        lost_types = _lost_errors()
        lost_count: dict[str, int] = {}
        inflight: dict = {}  # ObjectRef -> Task
        last_flush = last_show = time.monotonic()
        slots_checked, slots = 0.0, 1
        while todo or inflight:
            now = time.monotonic()
            if now - slots_checked > 5.0:  # nodes may join or leave
                slots = max(1, int(ray.cluster_resources().get("CPU", 1)))
                slots_checked = now
            while todo and len(inflight) < slots:
                t = todo.popleft()
                inflight[remote.remote(t)] = t
            prog.running = len(inflight)
            ready, _ = ray.wait(list(inflight), num_returns=1, timeout=0.5)
            for ref in ready:
                t = inflight.pop(ref)
                try:
                    row = ray.get(ref)
                except lost_types as exc:
                    n = lost_count[t.key] = lost_count.get(t.key, 0) + 1
                    prog.lost += 1
                    if n <= LOST_RETRIES:
                        todo.appendleft(t)
                        continue
                    row = _error_row(t, f"worker lost {n} times (after Ray's {RAY_RETRIES} "
                                        f"retries each): {type(exc).__name__}: {exc}")
                except ray.exceptions.RayError as exc:
                    row = _error_row(t, f"{type(exc).__name__}: {exc}")
                row["lost_workers"] = lost_count.get(t.key, 0)
                if row.get("code_version") != task_version(t):
                    prog.other_version += 1
                buffer.append(row)
                prog.done += 1
                prog.failed += row["status"] == "error"
                prog.deadline += row["status"] == "deadline"
                if on_row is not None:
                    on_row(row)
            prog.running = len(inflight)
            now = time.monotonic()
            if buffer and now - last_flush >= flush_s:
                store.append(buffer)
                buffer = []
                last_flush = now
            if now - last_show >= progress_s:
                show()
                last_show = now
    finally:
        try:
            if buffer:
                store.append(buffer)
        finally:
            ray.shutdown()
    prog.running = 0
    show(final=True)
    return prog


def _error_row(task: Task, message: str) -> dict:
    row = base_row(task)
    row.update(status="error", error=message[:4000], success=False,
               finished_at=time.time())
    row.pop("pid", None)
    row.pop("host", None)
    return row
