"""The daemon's pieces wired as the main loop will wire them (no MAVLink): reports into the
store, the picture into a problem, the worker with a stand-in planner, judge, decision."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from stealth_onboard.daemon.config import load_config
from stealth_onboard.daemon.decision import Reason, assess
from stealth_onboard.daemon.planner_worker import PlannerWorker, PlanRequest, Verdict, judge
from stealth_onboard.daemon.problem import NoGoalError, problem_for
from stealth_onboard.daemon.threat_store import ThreatStore
from stealth_onboard.geo import enu_km_to_geodetic
from stealth_onboard.link.messages import ThreatKind, ThreatReport
from stealth_onboard.planning.base import make_result
from stealth_onboard.planning.result import PlannerStatus

EXAMPLE = Path(__file__).resolve().parents[2] / "missions" / "daemon.example.yaml"
START = np.array([5.0, 5.0, 2.0])
DETOUR = [(17.0, 5.0, 2.0), (25.0, 13.0, 2.0), (25.0, 25.0, 2.0)]  # the example's goal


class Detour:
    """Stand-in planner: the direct line when the picture is empty, else a fixed detour."""

    name = "detour"

    def plan(self, problem, termination):
        termination.count()
        wp = ([problem.start_km, problem.goal_km] if len(problem.net) == 0
              else [problem.start_km, *DETOUR])
        return make_result(problem, self.name, PlannerStatus.EXACT, wp)

    replan = plan

    def reset(self):
        pass


def test_report_replan_decide():
    cfg = load_config(EXAMPLE)
    store = ThreatStore(cfg.origin, cfg.reports, cfg.known_threats)
    with PlannerWorker(Detour(), cfg.cycle.budget_s) as worker:
        # cycle 1: empty picture -> the direct route, nothing flown yet -> upload
        pic = store.snapshot()
        p1 = problem_for(cfg, pic, START, math.pi / 4, t0_s=0.0)
        worker.submit(PlanRequest.of(p1, cycle=1))
        out = worker.wait(5.0)
        assert judge(out, store.picture_id, out.finished_s, cfg.cycle.period_s) \
            is Verdict.USABLE
        first = assess(None, out.result, p1, cfg.decision)
        assert (first.upload, first.reason) == (True, Reason.NO_CURRENT_MISSION)
        flown = out.result.waypoints_km

        # a pop-up right on the route (P_t 0.5 at 4 km against the ellipsoid RCS ~0.3 m^2)
        lat, lon, alt = enu_km_to_geodetic(15.0, 15.0, 0.0, cfg.origin)
        popup = ThreatReport(threat_id=1, seq=1, time_observed_usec=1, lat_deg=lat,
                             lon_deg=lon, alt_m=alt, c1=1.5, c2_per_m2=0.3 / 4000.0**4,
                             kind=ThreatKind.POPUP, src_system=42, src_component=158)
        # an outcome requested before the pop-up is stale once it is in
        worker.submit(PlanRequest.of(p1, cycle=2))
        stale = worker.wait(5.0)
        assert store.ingest(popup, now_s=2.0).accepted
        assert judge(stale, store.picture_id, stale.finished_s, 1.0) is Verdict.STALE_PICTURE

        # cycle 3: the new picture -> the detour replaces the now unsafe direct route
        pic = store.snapshot(since=pic.picture_id)
        assert pic.changed == {"42/158/1"}
        p3 = problem_for(cfg, pic, START, math.pi / 4, t0_s=3.0)
        worker.submit(PlanRequest.of(p3, cycle=3))
        out = worker.wait(5.0)
        assert judge(out, store.picture_id, out.finished_s, 1.0) is Verdict.USABLE
        swap = assess(flown, out.result, p3, cfg.decision)
        assert (swap.upload, swap.reason) == (True, Reason.CURRENT_UNSAFE), swap.detail
        # judged as each outcome arrives (not after the test's own delays), so a loaded
        # machine cannot turn a fresh outcome into a TOO_OLD one
        assert worker.stats.finished == 3 and worker.stats.errors == 0


def test_no_goal_is_a_state(tmp_path):
    text = EXAMPLE.read_text().replace("goal: {x_km: 25, y_km: 25, z_km: 2, radius_km: 0.5}",
                                       "goal: null")
    (tmp_path / "d.yaml").write_text(text)
    cfg = load_config(tmp_path / "d.yaml")
    store = ThreatStore(cfg.origin, cfg.reports)
    with pytest.raises(NoGoalError, match="no goal"):
        problem_for(cfg, store.snapshot(), START, 0.0)


def test_with_the_registry_planner_on_scenario1():
    """The real planner through the worker: a flyable route to the goal, judged uploadable."""
    from stealth_onboard.physics.limits import check_route
    from stealth_onboard.planning.registry import make_planner
    from stealth_onboard.scenario import load_scenario

    planner = make_planner("improved-astar")
    cfg = load_config(EXAMPLE)
    scenario = load_scenario(EXAMPLE.parent / "scenario1.yaml")
    store = ThreatStore(cfg.origin, cfg.reports, [t for t in scenario.threats if not t.popup])
    pic = store.snapshot()
    p = problem_for(cfg, pic, START, math.pi / 4)
    # a budget no machine misses, so the verdict does not hang on the machine's load
    with PlannerWorker(planner, 30.0) as worker:
        worker.submit(PlanRequest.of(p, cycle=0))
        out = worker.wait(120.0)
    assert out is not None and not out.error, out.error
    assert judge(out, store.picture_id, out.request_s, 10.0) is Verdict.USABLE
    wp = out.result.waypoints_km
    np.testing.assert_allclose(wp[0], p.start_km)
    np.testing.assert_allclose(wp[-1], p.goal_km, atol=1e-9)
    assert check_route(wp, p.limits, start_course_rad=p.start_course_rad,
                       region=p.region) == []
    a = assess(None, out.result, p, cfg.decision)
    assert a.reason is Reason.NO_CURRENT_MISSION, a.detail
