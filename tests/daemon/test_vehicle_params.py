"""The airframe from the autopilot: the daemon reads the vehicle's cruise speed (and bank
limit) at start and plans with what the vehicle will fly; the configured values are checked
against it, a mismatch and an unanswered request told by STATUSTEXT. Also: the
``logs.missions_dir`` folder is made at start and every upload recorded in it.

The vehicle is the built-in sim (``sim.autopilot.run_vehicle``) in a thread of the test, the
daemon another, on 127.0.0.1. The STATUSTEXTs checked are the ones the daemon sent, read back
from its tlog. Waits poll a condition with generous timeouts.
"""

from __future__ import annotations

import contextlib
import threading
import time
from dataclasses import replace

import numpy as np
import pytest

from sim.autopilot import PARAMS_PLANE_4_4, VehicleConfig, run_vehicle
from stealth_onboard.cli.run import default_config
from stealth_onboard.daemon.config import LogConfig, refined_planner
from stealth_onboard.daemon.service import Daemon, DaemonOptions
from stealth_onboard.geo import enu_km_to_geodetic
from stealth_onboard.link.messages import MavComponent, StatusText
from stealth_onboard.link.mission_server import ServerFlavour
from stealth_onboard.link.tlog import read_tlog
from stealth_onboard.planning.registry import make_planner
from stealth_onboard.scenario import load_scenario
from tests.sim._sim_helpers import SIM_SCENARIO

pytestmark = pytest.mark.sil  # starts processes (see tests/conftest.py)

SCENARIO = load_scenario(SIM_SCENARIO)  # 500 km/h, 45 deg bank
VEHICLE_M_S = float(np.float32(SCENARIO.limits.speed_m_s))  # as a REAL32 parameter carries it


class Recording:
    """The daemon's own planner (the search wrapped in refinement), recording each problem's
    vehicle limits."""

    def __init__(self):
        self.inner = refined_planner(make_planner("improved-astar"))
        self.name = self.inner.name
        self.limits = []

    def plan(self, problem, termination=None):
        self.limits.append(problem.limits)
        return self.inner.plan(problem, termination)

    def replan(self, problem, termination=None):
        self.limits.append(problem.limits)
        return self.inner.replan(problem, termination)

    def reset(self):
        self.inner.reset()

    def offer(self, route_km):
        self.inner.offer(route_km)


def wait_for(cond, timeout_s: float, what: str):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


@contextlib.contextmanager
def flight(tmp_path, port: int, *, flavour: str = "ardupilot", params=None, airframe=None,
           speed_km_h: float = 500.0, missions_dir=None):
    """A sim vehicle (no mission, loitering in AUTO) and the daemon, goal (25, 25, 2) km,
    the daemon configured for ``speed_km_h``; yields (daemon, planner)."""
    stop = threading.Event()
    vcfg = VehicleConfig(scenario=SCENARIO, connect=(f"udpout:127.0.0.1:{port}",),
                         speedup=5.0, flavour=ServerFlavour(flavour), params=params,
                         airframe=airframe)
    vt = threading.Thread(target=run_vehicle, args=(vcfg, stop), name="vehicle", daemon=True)
    cfg = default_config(f"udpin:127.0.0.1:{port}")
    cfg = replace(cfg, limits=replace(cfg.limits, speed_m_s=speed_km_h / 3.6),
                  logs=LogConfig(tlog=tmp_path / "daemon.tlog", missions_dir=missions_dir))
    planner = Recording()
    goal = enu_km_to_geodetic(25.0, 25.0, 2.0, SCENARIO.origin)
    daemon = Daemon(cfg, DaemonOptions(goal_lla=goal, vehicle_timeout_s=30.0), planner=planner)
    rc: list[int] = []
    dt = threading.Thread(target=lambda: rc.append(daemon.run()), name="daemon", daemon=True)
    vt.start()
    dt.start()
    try:
        yield daemon, planner
    finally:
        daemon.request_stop()
        dt.join(20)
        stop.set()
        vt.join(10)
    assert not dt.is_alive() and rc == [0], rc
    assert not vt.is_alive()


def sent_texts(tmp_path) -> list[str]:
    """The STATUSTEXTs the daemon (component 195) sent, from its tlog."""
    return [m.text for _, m in read_tlog(tmp_path / "daemon.tlog")
            if isinstance(m, StatusText) and m.src_component == MavComponent.PATHPLANNER]


def planned_and_told(daemon, planner) -> bool:
    return len(planner.limits) >= 2 and daemon.status.pending == 0


@pytest.mark.parametrize(("flavour", "param"), [("ardupilot", "AIRSPEED_CRUISE"),
                                                ("px4", "FW_AIRSPD_TRIM")])
def test_cruise_speed_read_planned_with_and_a_mismatch_told(tmp_path, free_udp_port, flavour,
                                                             param):
    # configured 400 km/h (111.1 m/s), the vehicle cruises at 500 km/h (138.9 m/s): 25 % off
    with flight(tmp_path, free_udp_port(), flavour=flavour, speed_km_h=400.0) as (d, planner):
        wait_for(lambda: planned_and_told(d, planner), 60, "plans and the STATUSTEXTs sent")
    assert d.cruise_speed_m_s == pytest.approx(VEHICLE_M_S, rel=1e-9)
    # every problem is the vehicle's: its speed, so its turn radius
    assert {lim.speed_m_s for lim in planner.limits} == {d.cruise_speed_m_s}
    assert planner.limits[0].min_turn_radius_km == pytest.approx(
        VEHICLE_M_S ** 2 / (9.80665 * 1.0) / 1000.0, rel=1e-3)  # tan 45 deg = 1
    assert d.configured_limits.speed_m_s == pytest.approx(400.0 / 3.6)
    assert f"{param} 138.9 m/s != config 111.1" in sent_texts(tmp_path)
    s = d.summary()
    assert s["planned_speed_m_s"] == d.cruise_speed_m_s and s["cruise_speed_m_s"] == \
        d.cruise_speed_m_s


def test_cruise_speed_within_the_tolerance_is_planned_with_and_not_told(tmp_path,
                                                                       free_udp_port):
    # configured 480 km/h: the vehicle's 500 is 4 % off, inside the 10 % tolerance
    with flight(tmp_path, free_udp_port(), speed_km_h=480.0) as (d, planner):
        wait_for(lambda: planned_and_told(d, planner), 60, "plans")
    assert [lim.speed_m_s for lim in planner.limits] == [VEHICLE_M_S] * len(planner.limits)
    assert not [t for t in sent_texts(tmp_path) if "AIRSPEED_CRUISE" in t]


def test_older_plane_trim_arspd_cm_is_the_fallback(tmp_path, free_udp_port):
    """Plane before 4.5 has no AIRSPEED_CRUISE: TRIM_ARSPD_CM (cm/s) is read instead, and
    the bank limit from LIM_ROLL_CD (cdeg)."""
    with flight(tmp_path, free_udp_port(), params=PARAMS_PLANE_4_4, speed_km_h=400.0) as (
            d, planner):
        wait_for(lambda: planned_and_told(d, planner), 60, "plans and the STATUSTEXTs sent")
    cm_s = float(np.float32(SCENARIO.limits.speed_m_s * 100.0))
    assert d.cruise_speed_m_s == pytest.approx(cm_s / 100.0, rel=1e-9)
    assert {lim.speed_m_s for lim in planner.limits} == {d.cruise_speed_m_s}
    assert d.bank_limit_deg == pytest.approx(45.0)
    assert "TRIM_ARSPD_CM 138.9 m/s != config 111.1" in sent_texts(tmp_path)


def test_no_answer_plans_with_the_config_and_says_so(tmp_path, free_udp_port):
    with flight(tmp_path, free_udp_port(), flavour="px4", params=(), speed_km_h=400.0) as (
            d, planner):
        wait_for(lambda: planned_and_told(d, planner), 60, "plans and the STATUSTEXTs sent")
    assert d.cruise_speed_m_s is None and d.bank_limit_deg is None
    assert [lim.speed_m_s for lim in planner.limits] == [400.0 / 3.6] * len(planner.limits)
    texts = sent_texts(tmp_path)
    assert "cruise speed not read: planning 111.1 m/s" in texts
    assert "bank limit parameter not readable" in texts


def test_a_lower_vehicle_bank_limit_is_planned_with(tmp_path, free_udp_port):
    """The vehicle turns no tighter than its own limit: 30 deg there, 45 configured -> the
    planner's r_min is the 30 deg one (policy report: the vehicle is left as it is)."""
    from sim.vehicle import AirframeLimits

    airframe = AirframeLimits.from_vehicle_limits(replace(SCENARIO.limits, max_roll_deg=30.0))
    with flight(tmp_path, free_udp_port(), airframe=airframe) as (d, planner):
        wait_for(lambda: planned_and_told(d, planner), 60, "plans and the STATUSTEXTs sent")
    assert d.bank_limit_deg == pytest.approx(30.0, abs=1e-4)
    assert {round(lim.max_roll_deg, 4) for lim in planner.limits} == {30.0}
    assert "ROLL_LIMIT_DEG 30 < config 45: planning 30 deg" in sent_texts(tmp_path)


def test_missions_dir_made_at_start_and_each_upload_recorded(tmp_path, free_udp_port):
    missions = tmp_path / "records" / "missions"  # the parent exists, the folder does not
    (tmp_path / "records").mkdir()
    with flight(tmp_path, free_udp_port(), missions_dir=missions) as (d, _):
        wait_for(lambda: d.counters.uploads_ok >= 1, 60, "an upload")
    files = sorted(p.name for p in missions.iterdir())
    assert "upload-0001-ok.waypoints" in files, files
    assert len(files) == d.counters.uploads_ok + d.counters.uploads_failed
