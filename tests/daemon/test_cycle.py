"""The planning cycle (daemon/cycle.py) on its own: a threat store, a vehicle view fed
messages, a stand-in planner worker that answers each request at once, a fake uploader and a
ManualClock. No sockets, threads or processes. One flight geometry: the vehicle at (5, 5) km
flying north-east on a mission straight to the goal at (25, 25); a radar at (17, 13) makes
that line unsafe (peak P_net 0.73), a left detour by (9, 18) is safe (0.01), one by (12, 13)
is still unsafe (0.50)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from stealth_onboard.clock import ManualClock
from stealth_onboard.daemon.config import load_config
from stealth_onboard.daemon.cycle import Cycle, CyclePorts
from stealth_onboard.daemon.decision import DecisionMemory
from stealth_onboard.daemon.mission_swap import build_mission
from stealth_onboard.daemon.service import Counters
from stealth_onboard.daemon.threat_store import ThreatStore
from stealth_onboard.daemon.vehicle import VehicleView
from stealth_onboard.geo import enu_km_to_geodetic
from stealth_onboard.link.messages import (
    GlobalPositionInt,
    Heartbeat,
    MavMissionResult,
    MavSeverity,
    MissionCurrent,
    ThreatKind,
    ThreatReport,
)
from stealth_onboard.link.mission_client import MissionError, MissionTimeouts
from stealth_onboard.planning.base import make_result
from stealth_onboard.planning.result import PlannerStatus
from tests.daemon._planner_standins import StandInWorker

EXAMPLE = Path(__file__).resolve().parents[2] / "missions" / "daemon.example.yaml"
HERE = (5.0, 5.0, 2.0)
SAFE_VIA = (9.0, 18.0, 2.0)  # peak 0.01 against the radar
UNSAFE_VIA = (12.0, 13.0, 2.0)  # peak 0.50: lower than the straight line's 0.73, still unsafe


class Uploader:
    """The mission client as the cycle's swap uses it: what is uploaded is on board."""

    def __init__(self, on_board=(), refuse: bool = False):
        self.on_board = list(on_board)
        self.refuse = refuse
        self.uploads = 0
        self.current: list[int] = []

    def upload(self, items, timeouts=None):
        self.uploads += 1
        if self.refuse:
            raise MissionError(MavMissionResult.DENIED, "upload")
        self.on_board = list(items)

    def set_current(self, seq, timeouts=None):
        self.current.append(seq)

    def download(self, timeouts=None):
        return list(self.on_board)


class Flight:
    """A cycle wired to stand-ins, with the vehicle on the straight mission to the goal."""

    def __init__(self, routes, radar: bool = True, refuse: bool = False):
        self.cfg = load_config(EXAMPLE)
        self.clock = ManualClock(100.0)
        self.said: list[tuple[str, int]] = []
        self.events: list[dict] = []
        self.vehicle = VehicleView(1, 1)
        self.store = ThreatStore(self.cfg.origin, self.cfg.reports)
        self.routes = list(routes)  # (via points, interim) per answer, in order
        self.worker = StandInWorker(self._plan)
        goal = self.cfg.goal.xyz_km
        self.flown = build_mission([(3.0, 3.0, 2.0), goal], self.cfg.origin, False)
        self.uploader = Uploader(self.flown.items, refuse=refuse)
        self.downloads = 0
        ports = CyclePorts(clock=self.clock.now, say=self._say, event=self._event,
                           mission_client=lambda: self.uploader,
                           mission_timeouts=lambda: MissionTimeouts(),
                           load_mission=self._load_mission,
                           resolve_goal=self._no_goal_to_resolve)
        self.cycle = Cycle(self.cfg, ports, self.vehicle, Counters(), swap_margin_s=3.0,
                           worker=self.worker, store=self.store, origin=self.cfg.origin)
        self.cycle.mission = self.flown
        self.cycle.was_alive = True
        self.cycle.memory = DecisionMemory(start_radar_ids=frozenset(self.store.snapshot().ids))
        self._feed(MissionCurrent(seq=self.flown.first_seq))
        if radar:  # reported before the first cycle: the picture every plan is made for
            self.store.ingest(self._report(17.0, 13.0), self.clock.now())

    def _say(self, text, severity=MavSeverity.INFO):
        self.said.append((text, int(severity)))

    def _event(self, kind, **fields):
        self.events.append({"event": kind, **fields})

    def _load_mission(self, origin):
        self.downloads += 1
        return self.flown

    def _no_goal_to_resolve(self, *args):
        raise AssertionError("the goal is configured: nothing to resolve")

    def _plan(self, problem):
        via, interim = self.routes.pop(0) if self.routes else ((), False)
        r = make_result(problem, "stand-in", PlannerStatus.EXACT,
                        [problem.start_km, *via, problem.goal_km])
        r.interim = interim
        return r

    def _feed(self, msg):
        self.vehicle.update(replace(msg, src_system=1, src_component=1), self.clock.now())

    def _report(self, x_km, y_km):
        lat, lon, _ = enu_km_to_geodetic(x_km, y_km, 0.0, self.cfg.origin)
        return ThreatReport(threat_id=7, seq=1, time_observed_usec=1, lat_deg=lat,
                            lon_deg=lon, alt_m=584.0, c1=1.5, c2_per_m2=1e-14,
                            kind=ThreatKind.POPUP, radius_m=30_000.0, name="popup",
                            src_system=42, src_component=158)

    def run(self, dt_s: float = 1.0) -> None:
        """A cycle ``dt_s`` after the last: a heartbeat and a fix at HERE heading north-east."""
        self.clock.advance(dt_s)
        self._feed(Heartbeat())
        lat, lon, alt = enu_km_to_geodetic(*HERE, self.cfg.origin)
        v = 138.9 / math.sqrt(2.0)
        self._feed(GlobalPositionInt(time_boot_ms=int(self.clock.now() * 1000), lat_deg=lat,
                                     lon_deg=lon, alt_m=alt, vx_m_s=v, vy_m_s=v))
        self.cycle.run(self.clock.now())

    def kinds(self) -> list[str]:
        return [e["event"] for e in self.events]


def _via_on_board(f: Flight) -> np.ndarray:
    return f.cycle.mission.waypoints_km


def test_a_new_picture_is_answered_by_an_upload():
    f = Flight([((), False), ((SAFE_VIA,), False)], radar=False)
    f.run()  # plans the straight line for the empty picture
    f.store.ingest(f._report(17.0, 13.0), f.clock.now())  # a pop-up on the way
    f.run(0.25)  # the straight line's answer is for the old picture: dropped, planned again
    assert f.cycle.counters.plans_stale == 1 and f.uploader.uploads == 0
    f.run(0.25)
    c = f.cycle.counters
    assert (c.plans_usable, c.replans, c.uploads_ok, f.uploader.uploads) == (1, 1, 1, 1)
    assert f.kinds() == ["replan", "decision", "upload_ok"]
    assert f.events[1]["decision"] == "current_unsafe" and f.events[1]["picture_id"] == 1
    assert f.events[2]["reason"] == "current_unsafe" and f.events[2]["picture_id"] == 1
    assert f.cycle.mission is not f.flown and not f.cycle.mission_dirty
    np.testing.assert_allclose(_via_on_board(f)[0], SAFE_VIA, atol=1e-3)
    assert f.said == [(f"NEW ROUTE {len(_via_on_board(f))} wp (current_unsafe)",
                       int(MavSeverity.INFO))]
    assert f.cycle.memory.accepted.picture_id == 1 and not f.cycle.memory.unsafe_unanswered
    assert f.vehicle.mission_seq == f.cycle.mission.first_seq  # set current on the new one
    assert f.uploader.current == [f.cycle.mission.first_seq]


def test_a_safe_flown_mission_is_kept():
    f = Flight([((), False), ((), False)], radar=False)
    f.run()
    f.run()
    c = f.cycle.counters
    assert (c.cycles, c.plans_submitted, c.plans_usable) == (2, 2, 1)
    assert (c.uploads_ok, c.candidates_rejected, f.uploader.uploads) == (0, 0, 0)
    assert f.kinds() == ["replan", "decision"]
    assert f.events[1]["decision"] == "candidate_not_better_enough"
    assert f.cycle.mission is f.flown and f.said == []
    assert not f.cycle.wants_early()  # kept and safe: the next cycle at its period


def test_an_interim_answer_in_an_unsafe_picture_is_planned_again():
    f = Flight([((UNSAFE_VIA,), True), ((SAFE_VIA,), False)])
    f.run()
    f.run()  # the interim answer: better than flying on, yet unsafe: waited for once
    c = f.cycle.counters
    assert (c.uploads_waited, c.uploads_ok, f.uploader.uploads) == (1, 0, 0)
    assert f.kinds() == ["replan", "decision", "waited"]
    assert f.events[1]["decision"] == "current_unsafe"
    assert f.cycle.wants_early()  # the next cycle starts at once
    assert c.plans_submitted == 2 and f.cycle.mission is f.flown
    f.run(0.25)  # the search's next answer: safe, uploaded
    assert (c.uploads_waited, c.uploads_ok) == (1, 1)
    np.testing.assert_allclose(_via_on_board(f)[0], SAFE_VIA, atol=1e-3)
    assert not f.cycle.wants_early()


def test_a_failed_upload_keeps_the_flown_mission():
    f = Flight([((SAFE_VIA,), False)], refuse=True)
    f.run()
    f.run()
    c = f.cycle.counters
    assert (c.uploads_failed, c.uploads_ok, f.uploader.uploads) == (1, 0, 1)
    assert f.kinds() == ["replan", "decision", "upload_failed"]
    assert f.events[2]["step"] == "upload"
    assert f.said == [("UPLOAD failed at upload: retrying", int(MavSeverity.ERROR))]
    # nothing new is taken to be on board; what is there is unknown until downloaded
    assert f.cycle.mission is f.flown and f.cycle.mission_dirty
    assert f.cycle.memory.accepted is None and f.cycle.memory.unsafe_unanswered
    assert f.cycle.flown_route() is None and not f.cycle.can_act(f.clock.now())
    assert f.downloads == 0
    f.run(0.25)  # the next cycle downloads the vehicle's mission: the flown one, known again
    assert f.downloads == 1 and f.cycle.mission is f.flown and not f.cycle.mission_dirty
