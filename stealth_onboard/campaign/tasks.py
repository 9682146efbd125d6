"""One campaign task: a layout flown by one algorithm in one situation (and seed), as a row.

A :class:`Task` carries the layout's YAML text (so a worker on another machine needs no file),
the algorithm, the situation (compare's ``original`` or ``replanning``), a seed and the work
budget. :func:`run_task` flies it with :func:`~stealth_onboard.analysis.compare.run_one` and
returns one flat dict: the layout's features and every figure ``compare --json`` gives.

Determinism: what decides a task's result is its work budget, an
:class:`~stealth_onboard.planning.termination.ExpansionCap` on every planner call (counted
expansions: the improved A*'s look-aheads, SAS's and the reference's node expansions, D*'s
PROCESS-STATE calls), never wall time. The wall-clock ``deadline_s`` per call is only a stall
guard: if it ever says stop, the row is marked ``status="deadline"`` (its figures depend on
the machine's speed and are kept, flagged). docs/campaigns.md ("Determinism").
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import re
import socket
import tempfile
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..layouts import FAMILIES
from ..planning.registry import ALGORITHMS, REFERENCE
from ..planning.termination import AnyOf, Deadline, ExpansionCap
from ..scenario import Scenario, load_scenario

SITUATIONS = ("original", "replanning")
REPLAY = "replay"
"""The situation of a lock-step SITL replay task (``campaign --replay``)."""
REPLAY_ALGORITHMS = ALGORITHMS
"""What a replay task's daemon can plan with (ReplayOptions.planner, the daemon's
planner.name): every onboard planner; not the reference, which is no onboard planner."""

DEFAULT_BUDGETS: dict[str, int] = {
    # Counted expansions per planner call (what each planner passes to Termination.count).
    # Sized on 200 dense layouts (15-38 radars, docs/campaigns.md): an original plan took the
    # improved A* 13 look-aheads (median; 33 at most), SAS 2 000 expansions (26 000 at
    # most); no call of those 800 flights reached its budget. The reference's default is
    # not here: it is its lattice's size on each layout (reference_budget).
    "improved-astar": 200,
    "improved-astar-paper": 200,
    "sas": 50_000,
    "dstar": 500_000,
}
DEFAULT_DEADLINE_S = 120.0  # per planner call: a stall guard only (module docstring)
DEFAULT_DEADLINES: dict[str, float] = {REFERENCE: 1800.0}
"""Stall guards other than DEFAULT_DEADLINE_S: the reference's exhaustive search may take
minutes a call (docs/campaigns.md, "The reference")."""


def reference_budget(sc: Scenario) -> int:
    """The reference's default budget on ``sc``: the number of states its lattice has there
    (ReferencePlanner.lattice_states), so the cap never stops it before it has tried them
    all; what bounds it is the search itself (and the stall guard)."""
    from ..planning.reference import ReferencePlanner

    return ReferencePlanner().lattice_states(sc.limits, sc.region, float(sc.goal_km[2]))

SEED_COURSE_DEG = 30.0  # seed >= 1: the start course turned by up to this, either way
SEED_TRIGGER_SCALE = (0.8, 1.2)  # seed >= 1: each pop-up's time trigger scaled within this

WALL_COLUMNS = ("runtime_s", "replan_s", "wall_s", "host", "pid", "finished_at",
                "lost_workers", "cycle_p50_ms", "cycle_p99_ms", "cycle_max_ms",
                "over_budget_cycles", "lockstep_steps")
"""Columns that measure the machine, not the flight: they differ between runs and workers.
Every other column of a row with status ok is the same on every worker and machine."""


class TaskError(ValueError):
    """A bad campaign request (unknown algorithm or situation, bad budget)."""


@dataclass(frozen=True)
class Task:
    """One (layout, algorithm, situation, seed) flight with its work budget."""

    layout: str  # the scenario's name
    layout_file: str  # the path it was read from (as given)
    layout_sha256: str  # of the file's bytes: the key changes when the file does
    layout_text: str
    algorithm: str
    situation: str
    seed: int
    budget: int  # counted expansions per planner call
    deadline_s: float  # per planner call, the stall guard

    @property
    def key(self) -> str:
        """What decides the result: the layout's bytes, the algorithm, situation, seed and
        budget (not the deadline, which only guards)."""
        return task_key(self.layout, self.layout_sha256, self.algorithm, self.situation,
                        self.seed, self.budget)


def task_key(layout: str, sha256: str, algorithm: str, situation: str, seed: int,
             budget: int) -> str:
    return f"{layout}@{sha256[:16]}|{algorithm}|{situation}|seed={seed}|budget={budget}"


def layout_files(paths) -> list[Path]:
    """Scenario files from files and folders (a folder: its ``*.yaml`` / ``*.yml``, sorted,
    not recursive). A missing path or a folder without layouts raises TaskError."""
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted([*p.glob("*.yaml"), *p.glob("*.yml")])
            if not found:
                raise TaskError(f"{p}: no scenario files (*.yaml) in this folder")
            out += found
        elif p.is_file():
            out.append(p)
        else:
            raise TaskError(f"{p}: no such file or folder")
    seen: set[Path] = set()
    return [p for p in out if not (p.resolve() in seen or seen.add(p.resolve()))]


def make_tasks(paths, algorithms, situations=SITUATIONS, seeds: int = 1,
               budgets: dict[str, int] | None = None,
               deadline_s: float | None = None, reference: bool = False) -> list[Task]:
    """Every (layout, algorithm, situation, seed) task, in that order; ``reference`` adds the
    reference planner's tasks for each layout, situation and seed. ``deadline_s`` None: each
    algorithm's default stall guard (DEFAULT_DEADLINES, else DEFAULT_DEADLINE_S). Every file
    is read and validated here (a bad file raises its ScenarioError naming the field)."""
    algs = list(algorithms) + ([REFERENCE] if reference and REFERENCE not in algorithms else [])
    for a in algs:
        if a not in (*ALGORITHMS, REFERENCE):
            raise TaskError(f"unknown algorithm {a!r}: expected some of "
                            f"{', '.join((*ALGORITHMS, REFERENCE))}")
    for s in situations:
        if s not in SITUATIONS:
            raise TaskError(f"unknown situation {s!r}: expected some of {', '.join(SITUATIONS)}")
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise TaskError(f"seeds must be a positive integer, got {seeds!r}")
    budgets = {**DEFAULT_BUDGETS, **(budgets or {})}
    if deadline_s is not None and not (math.isfinite(deadline_s) and deadline_s > 0):
        raise TaskError(f"deadline must be a positive number of seconds, got {deadline_s!r}")
    tasks = []
    for path in layout_files(paths):
        raw = path.read_bytes()
        sc = load_scenario(path)  # validates: ScenarioError names the file and field
        sha = hashlib.sha256(raw).hexdigest()
        text = raw.decode("utf-8")
        for a in algs:
            b = budgets[a] if a in budgets or a != REFERENCE else reference_budget(sc)
            if isinstance(b, bool) or not isinstance(b, int) or b < 1:
                raise TaskError(f"budget of {a} must be a positive integer, got {b!r}")
            d = deadline_s if deadline_s is not None else DEFAULT_DEADLINES.get(
                a, DEFAULT_DEADLINE_S)
            for s in situations:
                for seed in range(seeds):
                    tasks.append(Task(sc.name, str(path), sha, text, a, s, seed, b, float(d)))
    unique: dict[str, Task] = {}
    for t in tasks:
        unique.setdefault(t.key, t)
    return list(unique.values())


def make_replay_tasks(paths, algorithms=REPLAY_ALGORITHMS, seeds: int = 1,
                      deadline_s: float | None = None,
                      budget_work: int | None = None) -> list[Task]:
    """One lock-step replay task per (layout, algorithm, seed), situation :data:`REPLAY`, its
    daemon planning with that algorithm. The budget is the replay's work budget per planning
    cycle, ``budget_work`` P_Net point-radar pairs (None: ``sim.replay.lockstep_work`` of the
    default options, what ``stealth-onboard replay`` uses), so it is part of the key."""
    from sim.replay import ReplayOptions, lockstep_work

    for a in algorithms:
        if a not in REPLAY_ALGORITHMS:
            raise TaskError(f"--replay: the replay's daemon plans with one of "
                            f"{', '.join(REPLAY_ALGORITHMS)}, got {a!r}")
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise TaskError(f"seeds must be a positive integer, got {seeds!r}")
    if budget_work is None:
        budget = int(lockstep_work(ReplayOptions()))
    elif isinstance(budget_work, bool) or not isinstance(budget_work, int) or budget_work < 1:
        raise TaskError(f"--budget-work must be a positive integer, got {budget_work!r}")
    else:
        budget = budget_work
    tasks = []
    for path in layout_files(paths):
        raw = path.read_bytes()
        sc = load_scenario(path)
        sha = hashlib.sha256(raw).hexdigest()
        for a in algorithms:
            for seed in range(seeds):
                tasks.append(Task(sc.name, str(path), sha, raw.decode("utf-8"), a, REPLAY, seed,
                                  budget, float(deadline_s or DEFAULT_DEADLINE_S)))
    unique: dict[str, Task] = {}
    for t in tasks:
        unique.setdefault(t.key, t)
    return list(unique.values())


# --- on the worker ---------------------------------------------------------------------------


class StallGuard(Deadline):
    """A :class:`Deadline` that remembers whether it ever said stop (the row is then
    ``status="deadline"``)."""

    fired = False

    def should_stop(self) -> bool:
        if super().should_stop():
            self.fired = True
        return self.fired


def load_layout(task: Task) -> Scenario:
    """The task's scenario: from its file when that file here has the same bytes, else from
    the text it carries (written to a temporary file of the same name)."""
    p = Path(task.layout_file)
    try:
        if p.is_file() and hashlib.sha256(p.read_bytes()).hexdigest() == task.layout_sha256:
            return load_scenario(p)
    except OSError:
        pass
    with tempfile.TemporaryDirectory(prefix="campaign-") as d:
        q = Path(d) / p.name
        q.write_text(task.layout_text, encoding="utf-8")
        return load_scenario(q)


def vary(sc: Scenario, seed: int, sha256: str) -> Scenario:
    """Seed 0: the layout as written. Seed k >= 1: the start course turned by up to
    SEED_COURSE_DEG either way and each pop-up's time trigger scaled within
    SEED_TRIGGER_SCALE, drawn from (k, the layout's bytes) only: the same variant
    everywhere."""
    if seed == 0:
        return sc
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(sha256[:15], 16)]))
    course = sc.start_course_rad + math.radians(rng.uniform(-SEED_COURSE_DEG, SEED_COURSE_DEG))
    course = math.atan2(math.sin(course), math.cos(course))
    threats = []
    for t in sc.threats:
        scale = rng.uniform(*SEED_TRIGGER_SCALE)
        if t.popup and t.trigger.at_time_s is not None:
            trig = dataclasses.replace(t.trigger, at_time_s=float(t.trigger.at_time_s * scale))
            t = dataclasses.replace(t, trigger=trig)
        threats.append(t)
    return dataclasses.replace(sc, start_course_rad=course, threats=tuple(threats), _net=None)


def features(sc: Scenario) -> dict:
    """The layout's features stored in every row."""
    lim = sc.limits
    m = re.fullmatch(r"([a-z]+)-s\d+-k\d+", sc.name)  # layouts.layout_name's pattern
    family = m.group(1) if m and m.group(1) in FAMILIES else "custom"
    return {
        "family": family,
        "n_radars": len(sc.threats),
        "n_popups": int(sc.popup_mask.sum()),
        "region_x_km": float(sc.region.x_km[1] - sc.region.x_km[0]),
        "region_y_km": float(sc.region.y_km[1] - sc.region.y_km[0]),
        "straight_km": float(math.dist(sc.start_km[:2], sc.goal_km[:2])),
        "speed_km_h": float(lim.speed_m_s * 3.6),
        "bank_deg": float(lim.max_roll_deg),
        "r_min_km": float(lim.min_turn_radius_km),
    }


_warm = False


def _warm_up() -> None:
    """Compile or load the P_Net kernel once per worker process, before any timing."""
    global _warm
    if not _warm:
        from ..physics import kernel

        kernel.warm_up()
        _warm = True


def base_row(task: Task) -> dict:
    """The task's own columns, and the code version of this process (campaign/version.py)."""
    from .version import code_version

    return {"task_key": task.key, "code_version": code_version(task.situation == REPLAY),
            "layout": task.layout, "layout_file": task.layout_file,
            "layout_sha256": task.layout_sha256, "algorithm": task.algorithm,
            "situation": task.situation, "seed": task.seed, "budget": task.budget,
            "deadline_s": task.deadline_s, "host": socket.gethostname(), "pid": os.getpid()}


def task_version(task: Task) -> str:
    """The code version a row of ``task`` made by this process's code has."""
    from .version import code_version

    return code_version(task.situation == REPLAY)


def run_task(task: Task) -> dict:
    """Fly ``task``; one flat row. Never raises for the task's own failures: an exception is
    the row's ``status="error"`` with its text in ``error``."""
    if task.situation == REPLAY:
        return run_replay_task(task)
    t0 = time.perf_counter()
    row = base_row(task)
    try:
        _warm_up()
        sc = vary(load_layout(task), task.seed, task.layout_sha256)
        row.update(features(sc))
        guards: list[StallGuard] = []

        def termination():
            g = StallGuard(task.deadline_s)
            guards.append(g)
            return AnyOf(ExpansionCap(task.budget), g)  # the cap is asked first

        from ..analysis.compare import run_one

        r = run_one(sc, task.situation, task.algorithm, termination=termination)
        row.update(figures(r))
        row["status"] = "deadline" if any(g.fired for g in guards) else "ok"
        row["error"] = None
    except Exception as exc:  # recorded, never dropped (a lost worker is the runner's)
        tb = traceback.format_exception(type(exc), exc, exc.__traceback__)
        row["status"] = "error"
        row["error"] = f"{type(exc).__name__}: {exc}\n{''.join(tb[-3:])}"[:4000]
    row["success"] = bool(row["status"] != "error" and row.get("reached_goal")
                          and row.get("n_violations") == 0)
    row["wall_s"] = time.perf_counter() - t0
    row["finished_at"] = time.time()
    return row


def run_replay_task(task: Task) -> dict:
    """Replay ``task``'s layout in lock-step SITL as ``stealth-onboard replay LAYOUT --seed
    SEED`` does (vehicle, emitter and daemon as processes on free 127.0.0.1 ports), the
    daemon planning with ``task.algorithm``; one flat row. The processes' files go to a
    temporary folder, removed afterwards. Errors are the row's ``status="error"``, as in
    :func:`run_task`.
    """
    t0 = time.perf_counter()  # wall: the row's wall_s, reported only
    row = base_row(task)
    try:
        from sim.replay import ReplayOptions, replay

        with tempfile.TemporaryDirectory(prefix="campaign-replay-") as d:
            p = Path(task.layout_file)
            try:
                same = p.is_file() and hashlib.sha256(p.read_bytes()).hexdigest() == \
                    task.layout_sha256
            except OSError:
                same = False
            if not same:  # another machine: the text the task carries, under its file name
                p = Path(d) / p.name
                p.write_text(task.layout_text, encoding="utf-8")
            row.update(features(load_scenario(p)))
            rep = replay(p, ReplayOptions(seed=task.seed, budget_work=float(task.budget),
                                          planner=task.algorithm, workdir=Path(d) / "run"))
        row.update(replay_figures(rep))
        row["status"] = "ok"
        row["error"] = None
    except Exception as exc:
        tb = traceback.format_exception(type(exc), exc, exc.__traceback__)
        row["status"] = "error"
        row["error"] = f"{type(exc).__name__}: {exc}\n{''.join(tb[-3:])}"[:4000]
    row["success"] = bool(row["status"] != "error" and row.get("reached_goal")
                          and row.get("n_violations") == 0)
    row["wall_s"] = time.perf_counter() - t0  # wall: reported only
    row["finished_at"] = time.time()  # wall: the record's stamp
    return row


def replay_figures(rep) -> dict:
    """A :class:`~sim.replay.ReplayReport`'s figures, flat: the deterministic ones and (in
    :data:`WALL_COLUMNS`) its wall-time cycle figures."""
    d = rep.to_dict()
    wall = d["wall"]
    cyc = wall.get("cycle_ms") or {}
    return {
        "distance_km": float(rep.flown_distance_km),
        "p_h": float(rep.p_h),
        "reached_goal": bool(rep.reached_goal),
        "n_violations": len(rep.violations),
        "violations": json.dumps(d["violations"], allow_nan=False, default=str),
        "n_replans": int(rep.replans),
        "uploads_ok": int(rep.uploads_ok),
        "uploads_failed": int(rep.uploads_failed),
        "flight_time_s": float(rep.flight_time_s),
        "max_roll_deg": float(rep.max_roll_deg),
        "reports_rejected": int(rep.reports_rejected),
        "daemon_exit_code": rep.daemon_exit_code,
        "popups": json.dumps(d["popups"], default=str),
        "cycle_p50_ms": cyc.get("p50"),
        "cycle_p99_ms": cyc.get("p99"),
        "cycle_max_ms": cyc.get("max"),
        "over_budget_cycles": wall.get("over_budget_cycles"),
        "lockstep_steps": wall.get("lockstep_steps"),
    }


def figures(r) -> dict:
    """Every figure of a :class:`~stealth_onboard.analysis.compare.CompareRow` (``compare --json``'s
    and the planner answers'), flat."""
    results = r.outcome.results
    d = r.to_dict()
    return {
        "distance_km": float(r.distance_km),
        "p_h": float(r.p_h),
        "p_h_unreplanned": None if r.p_h_unreplanned is None else float(r.p_h_unreplanned),
        "runtime_s": float(r.runtime_s),
        "replan_s": float(r.replan_s),
        "reached_goal": bool(r.reached_goal),
        "n_violations": len(r.violations),
        "violations": json.dumps(d["violations"], allow_nan=False, default=str),
        "n_replans": int(r.n_replans),
        "n_calls": len(results),
        "statuses": ",".join(x.status.value for x in results),
        "n_cut": sum(not x.complete for x in results),
        "expansions": int(sum(int(x.stats.get("expansions", 0)) for x in results)),
        "stopped": "; ".join(x.message for x in results if x.message) or None,
        "route": json.dumps(d["route"]),
    }
