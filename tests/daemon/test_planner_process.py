"""The planner in its own process: the same plans as in a thread, deadline and cancel across
the boundary, a killed or hung child replaced, stop and the parent's death leave no process.

Stand-in planners live in ``_planner_standins`` (a spawned child imports them by name). Waits
poll for a condition with generous timeouts; nothing asserts on elapsed time but bounds far
from what the code does.
"""

from __future__ import annotations

import contextlib
import math
import os
import pickle
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import psutil
import pytest

from stealth_onboard.daemon.config import ConfigError, load_config
from stealth_onboard.daemon.planner_process import (
    ConfiguredPlanner,
    PlannerProcessError,
    ProcessPlannerWorker,
    make_worker,
)
from stealth_onboard.daemon.planner_worker import PlannerWorker, PlanRequest, Verdict, judge
from stealth_onboard.daemon.problem import problem_for
from stealth_onboard.daemon.threat_store import ThreatStore
from stealth_onboard.physics.detection import NettedRadar, RadarSite
from stealth_onboard.planning.result import PlannerStatus
from stealth_onboard.scenario import load_scenario
from tests.daemon._planner_standins import (
    START,
    ToyFactory,
    broken_factory,
    slow_factory,
    toy_problem,
)

pytestmark = pytest.mark.sil  # starts processes (see tests/conftest.py)

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "missions" / "daemon.example.yaml"
def wait_for(cond, timeout_s: float, what: str):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        value = cond()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def gone(pid: int) -> bool:
    """No such process any more (or only its zombie, where nobody reaps orphans)."""
    try:
        return psutil.Process(pid).status() == psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return True


def test_the_same_plans_in_the_child_process_and_in_thread():
    # the daemon's configured planner (improved A* + refinement) on scenario 1: a plan, a
    # replan from further on with the first route offered as the flown one, then a pop-up.
    # The budget is far beyond what a plan takes, so every request ends by finishing (as
    # with Never) and both must give identical routes; the learned h must persist in the
    # child between requests as it does in the thread (learned_states).
    cfg = load_config(EXAMPLE)
    sc = load_scenario(ROOT / "missions" / "scenario1.yaml")
    known = [t for t in sc.threats if not t.popup]
    popup = next(t for t in sc.threats if t.popup)
    p1 = problem_for(cfg, ThreatStore(cfg.origin, cfg.reports, known).snapshot(), START,
                     math.pi / 4)
    p2 = p1.moved_to(START + np.array([0.4, 0.4, 0.0]), math.pi / 4)
    net3 = problem_for(cfg, ThreatStore(cfg.origin, cfg.reports, [*known, popup]).snapshot(),
                       START, 0.0).net
    p3 = replace(p2, net=net3, active=np.ones(len(net3), bool), picture_id=p1.picture_id + 1)

    def run(worker):
        results = []
        with worker as w:
            for i, p in enumerate((p1, p2, p3)):
                seed = results[-1].waypoints_km if results else None
                w.submit(PlanRequest.of(p, cycle=i, seed_km=seed))
                out = w.wait(120.0)
                assert out is not None and not out.error, out
                results.append(out.result)
            assert w.stats.finished == 3 and w.stats.restarts == 0
        return results

    factory = ConfiguredPlanner.of(cfg)
    threaded = run(PlannerWorker(factory(), budget_s=60.0))
    in_child = run(ProcessPlannerWorker(factory, budget_s=60.0))
    for t, c in zip(threaded, in_child, strict=True):
        assert t.status is c.status is PlannerStatus.EXACT
        np.testing.assert_array_equal(c.waypoints_km, t.waypoints_km)
        assert c.cost == t.cost
        assert c.stats["learned_states"] == t.stats["learned_states"]
    learned = [r.stats["learned_states"] for r in in_child]
    assert learned[1] > learned[0]  # the second request replanned with what the first learned


def test_a_planner_process_killed_mid_plan_is_replaced(tmp_path):
    marker = tmp_path / "planning"
    with ProcessPlannerWorker(ToyFactory(str(marker)), budget_s=30.0) as w:
        first = w.pid
        w.submit(PlanRequest.of(toy_problem(t0_s=1.0, picture_id=1)))
        wait_for(marker.exists, 30, "the child planning")
        assert int(marker.read_text()) == first
        os.kill(first, signal.SIGKILL)
        out = w.wait(30.0)
        assert out is not None and out.lost and out.result is None
        assert out.error == "planner process died (exit code -9)"
        assert judge(out, 1, time.monotonic(), 60.0) is Verdict.FAILED  # the mission is kept
        assert gone(first)
        w.submit(PlanRequest.of(toy_problem(t0_s=0.0, picture_id=2)))
        again = w.wait(60.0)  # planned by a new child, once it is up
        assert again is not None and not again.lost and not again.error
        assert judge(again, 2, time.monotonic(), 60.0) is Verdict.USABLE
        assert again.result.stats["calls"] == 1  # a fresh planner in a fresh process
        assert w.pid not in (None, first)
        stats = w.stats
        assert stats.restarts == 1 and stats.errors == 0 and stats.finished == 2
        assert w.last_restart == "died (exit code -9)"


def test_a_hung_planner_process_is_replaced_after_the_timeout(tmp_path):
    marker = tmp_path / "planning"
    with ProcessPlannerWorker(ToyFactory(str(marker)), budget_s=0.1,
                              process_timeout_s=3.0) as w:
        first = w.pid
        assert w.answer_timeout_s == 3.0  # max(3 x 0.1 s, 3 s)
        w.submit(PlanRequest.of(toy_problem(t0_s=-1.0)))  # sleeps, deaf to its deadline
        wait_for(marker.exists, 30, "the child planning")
        # the loop's side never waits for the hung child: these calls return while it still
        # hangs (the same child, not replaced yet: that takes the 3 s answer timeout)
        w.submit(PlanRequest.of(toy_problem(t0_s=0.0, picture_id=3)))
        assert w.poll() is None and not w.ready() and w.busy
        assert w.stats.restarts == 0 and w.pid == first
        out = w.wait(30.0)
        assert out is not None and out.lost and out.picture_id == 0
        assert out.error == "planner process no answer in 3 s" and out.elapsed_s >= 3.0
        assert out.over_budget
        wait_for(lambda: gone(first), 10, "the hung child killed")
        again = w.wait(60.0)  # the waiting request, planned by the replacement
        assert again is not None and again.picture_id == 3
        assert again.result.status is PlannerStatus.EXACT
        assert w.stats.restarts == 1 and w.pid != first


def test_cancel_and_deadline_cross_the_boundary(tmp_path):
    marker = tmp_path / "planning"
    with ProcessPlannerWorker(ToyFactory(str(marker)), budget_s=30.0) as w:
        w.submit(PlanRequest.of(toy_problem(t0_s=1.0)))
        wait_for(marker.exists, 30, "the child planning")
        w.cancel()
        out = w.wait(20.0)
    # the planner itself saw the cancellation: its termination's reason is its message
    assert out.cancelled and out.result.status is PlannerStatus.APPROXIMATE
    # (the child's clock cannot be injected across the process boundary: the bound on the
    # time only means "did not hang"; the message says the cancel stopped it)
    assert out.result.message == "cancelled" and out.elapsed_s < 20.0
    with ProcessPlannerWorker(ToyFactory(), budget_s=0.2, deadline_fraction=0.85) as w:
        w.submit(PlanRequest.of(toy_problem(t0_s=1.0)))
        out = w.wait(20.0)
        w.submit(PlanRequest.of(toy_problem(t0_s=1.0)))  # a cancel of the last one is
        w.cancel()  # not one of the next
        cancelled = w.wait(20.0)
        w.submit(PlanRequest.of(toy_problem(t0_s=1.0)))
        after = w.wait(20.0)
    assert out.result.message == "deadline of 170 ms" and not out.cancelled
    # not before the deadline (both stamps and the deadline on the child's monotonic
    # clock); the upper bound only means "did not hang" (no clock crosses the boundary)
    assert 0.17 <= out.elapsed_s < 20.0
    assert cancelled.cancelled or cancelled.result.message == "deadline of 170 ms"
    assert not after.cancelled and after.result.message == "deadline of 170 ms"


def test_stop_leaves_no_process(tmp_path):
    w = ProcessPlannerWorker(ToyFactory(), budget_s=0.2).start()
    idle = w.pid
    w.submit(PlanRequest.of(toy_problem(t0_s=0.0)))
    assert w.wait(30.0).result.complete
    assert w.stop(timeout_s=2.0) and gone(idle)
    with pytest.raises(RuntimeError, match="stopped"):
        w.submit(PlanRequest.of(toy_problem(t0_s=0.0)))
    # a child deaf to the cancel (hung) is terminated, then killed, by its PID
    marker = tmp_path / "planning"
    w = ProcessPlannerWorker(ToyFactory(str(marker)), budget_s=30.0).start()
    hung = w.pid
    w.submit(PlanRequest.of(toy_problem(t0_s=-1.0)))
    wait_for(marker.exists, 30, "the child planning")
    assert psutil.pid_exists(hung)
    assert w.stop(timeout_s=1.0) and gone(hung)
    assert w.pid is None


@pytest.mark.parametrize("hung", [False, True])
def test_the_child_exits_when_its_parent_dies(tmp_path, hung):
    # idle, the child sees its pipe close; inside a plan that never ends (deaf to any
    # termination), only its watch on os.getppid() can end it
    script = tmp_path / "parent.py"
    script.write_text(textwrap.dedent(f"""
        import sys, time
        sys.path[:0] = {[str(ROOT), *sys.path]!r}
        from pathlib import Path
        from stealth_onboard.daemon.planner_process import ProcessPlannerWorker
        from stealth_onboard.daemon.planner_worker import PlanRequest
        from tests.daemon._planner_standins import ToyFactory, toy_problem

        if __name__ == "__main__":
            marker = Path({str(tmp_path / "planning")!r})
            w = ProcessPlannerWorker(ToyFactory(str(marker)), budget_s=0.2).start()
            if {hung!r}:
                w.submit(PlanRequest.of(toy_problem(t0_s=-1.0)))
                while not marker.exists():
                    time.sleep(0.02)
            print(w.pid, flush=True)
            time.sleep(600)
    """))
    parent = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True,
                              cwd=tmp_path)
    helpers = []
    try:
        child = int(parent.stdout.readline())
        helpers = psutil.Process(parent.pid).children()  # the child, spawn's resource tracker
        assert psutil.Process(child).ppid() == parent.pid
        parent.kill()  # SIGKILL: no atexit, no stop()
        parent.wait(10)
        wait_for(lambda: gone(child), 20, "the orphaned planner process to exit")
    finally:
        parent.kill()
        parent.wait(10)
        parent.stdout.close()
        for proc in helpers:  # whatever the test found, nothing is left running
            with contextlib.suppress(psutil.NoSuchProcess):
                proc.kill()


def test_a_planner_that_cannot_be_built_fails_the_start(tmp_path):
    w = ProcessPlannerWorker(broken_factory, budget_s=0.2)
    with pytest.raises(PlannerProcessError, match="ValueError: no such planner option: warp"):
        w.start()
    assert w.pid is None and w.stop()
    # a configured option the planner does not have stops the load, before any process
    text = EXAMPLE.read_text().replace("options: {}", "options: {warp: 9}")
    (tmp_path / "d.yaml").write_text(text)
    with pytest.raises(ConfigError, match=r"d\.yaml: planner\.options\.warp"):
        load_config(tmp_path / "d.yaml")


def test_the_configured_planner_pickles_with_its_typed_options(tmp_path):
    """What the child process receives: the planner block with its options object, which
    builds the same planner there."""
    text = EXAMPLE.read_text().replace("options: {}", "options: {horizon: 3, step_rule: "
                                       "{min_km: 3}}")
    (tmp_path / "d.yaml").write_text(text)
    recipe = ConfiguredPlanner.of(load_config(tmp_path / "d.yaml"))
    again = pickle.loads(pickle.dumps(recipe))
    assert again == recipe and again.planner.options.step_rule.min_km == 3.0
    built = again().inner
    assert (built.horizon, built.step_rule.min_km) == (3, 3.0)


def test_a_start_that_does_not_end_is_bounded_and_leaves_no_process():
    import threading

    w = ProcessPlannerWorker(slow_factory, budget_s=0.2, start_timeout_s=1.0)
    with pytest.raises(PlannerProcessError, match="was not ready within 1 s"):
        w.start()
    assert w.stop() and w.pid is None
    w = ProcessPlannerWorker(slow_factory, budget_s=0.2).start(wait=False)
    pid = wait_for(lambda: w.pid, 30, "the child started")
    stop = threading.Event()
    stop.set()  # a SIGTERM during the daemon's start
    with pytest.raises(PlannerProcessError, match="stopped while"):
        w.wait_ready(abort=stop)
    assert w.stop(timeout_s=1.0) and gone(pid)


def test_make_worker_follows_planner_isolation(tmp_path):
    cfg = load_config(EXAMPLE)
    assert isinstance(make_worker(cfg), ProcessPlannerWorker)  # the default
    threaded = replace(cfg, planner=replace(cfg.planner, isolation="thread"))
    w = make_worker(threaded)
    assert isinstance(w, PlannerWorker) and w.planner.inner.name == "improved-astar"
    given = ToyFactory()()
    w = make_worker(cfg, planner=given)  # an object the caller made stays in its process
    assert isinstance(w, PlannerWorker) and w.planner is given
    w = make_worker(cfg, factory=ToyFactory())
    assert isinstance(w, ProcessPlannerWorker) and w.answer_timeout_s == 5.0


def test_the_net_crosses_without_its_caches_and_is_reused_while_unchanged():
    # the child rebuilds the net from its constructor fields and keeps the same object while
    # the picture is unchanged (planners recognise an unchanged picture by it); the RCS model
    # is sent once
    from stealth_onboard.daemon.planner_process import _Packer, _Unpacker

    packer, unpacker = _Packer(), _Unpacker()
    p = toy_problem(0.0)
    object.__setattr__(p.net, "_big_cache", np.zeros(10**6))
    first = packer.pack(PlanRequest.of(p))
    assert first[5] is p.net.rcs and "_big_cache" not in first[3]
    import pickle

    assert len(pickle.dumps(first)) < 4000
    q1, _ = unpacker.unpack(first)
    moved = replace(p, net=NettedRadar(p.net.sites, p.net.rcs), start_km=START + 1.0)
    second = packer.pack(PlanRequest.of(moved))
    assert second[5] is None  # the RCS model by its token only
    q2, _ = unpacker.unpack(second)
    assert q2.net is q1.net and q2.net.rcs is q1.net.rcs
    assert list(q2.start_km) == list(START + 1.0)
    bigger = NettedRadar((*p.net.sites, RadarSite("r2", 5.0, 9.0, 0.0, 2.0, 1e-17)), p.net.rcs)
    third = packer.pack(PlanRequest.of(replace(p, net=bigger, active=np.ones(2, bool))))
    q3, _ = unpacker.unpack(third)
    assert q3.net is not q1.net and len(q3.net) == 2 and q3.net.rcs is q1.net.rcs
