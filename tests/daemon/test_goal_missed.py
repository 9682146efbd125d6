"""The goal is reached when a fix comes within its radius, not when the last waypoint is
reported reached: an autopilot reports it when abeam, however far off (a set-current onto
the goal from too close to turn in), and then circles there. The daemon then plans on, and
the mission it flew is over (nothing of it to keep). No MAVLink: messages are fed in."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from stealth_onboard.daemon.config import load_config
from stealth_onboard.daemon.mission_swap import VehicleMission
from stealth_onboard.daemon.service import (
    LOCKSTEP_LINK_WAIT_S,
    MIN_LINK_WAIT_S,
    Daemon,
    DaemonOptions,
)
from stealth_onboard.geo import enu_km_to_geodetic
from stealth_onboard.link.messages import GlobalPositionInt, Heartbeat, MissionItemReached

EXAMPLE = Path(__file__).resolve().parents[2] / "missions" / "daemon.example.yaml"


def _daemon() -> Daemon:
    cfg = load_config(EXAMPLE)
    d = Daemon(cfg, DaemonOptions())
    goal = np.array(cfg.goal.xyz_km)
    d.mission = VehicleMission(items=(), waypoints_km=np.array([goal - [8.0, 8.0, 0.0], goal]),
                               first_seq=1)
    return d


def _vehicle(d: Daemon, msg) -> None:
    d._dispatch(replace(msg, src_system=d.vehicle.sysid, src_component=d.vehicle.compid))


def _fix(d: Daemon, xyz_km, t_boot_ms: int = 0) -> GlobalPositionInt:
    lat, lon, alt = enu_km_to_geodetic(*xyz_km, d.origin)
    return GlobalPositionInt(time_boot_ms=t_boot_ms, lat_deg=float(lat), lon_deg=float(lon),
                             alt_m=float(alt), vx_m_s=0.0, vy_m_s=138.0)


def test_the_last_waypoint_passed_off_the_goal_is_not_the_goal_reached():
    d = _daemon()
    goal = np.array(d.config.goal.xyz_km)
    _vehicle(d, _fix(d, goal + [1.5, -0.4, 0.0]))  # abeam, 1.55 km off
    _vehicle(d, MissionItemReached(seq=2))  # the mission's last waypoint (the goal)
    assert not d.cycle.at_goal() and not d.goal_reached
    assert d.cycle.mission_over()
    assert [e["event"] for e in d.events] == ["goal_missed"]
    assert d.cycle.flown_route() is None  # nothing of the flown mission is offered or kept
    assert not d.cycle.at_goal()
    assert [e["event"] for e in d.events] == ["goal_missed"]  # told once
    # circling there, it then passes within the radius: the goal is reached
    _vehicle(d, _fix(d, goal + [0.3, 0.2, 0.0], 1000))
    assert d.cycle.at_goal() and d.goal_reached
    assert [e["event"] for e in d.events] == ["goal_missed", "goal_reached"]


def test_the_last_waypoint_reached_within_the_radius_is_the_goal():
    d = _daemon()
    goal = np.array(d.config.goal.xyz_km)
    _vehicle(d, _fix(d, goal + [-2.0, -2.0, 0.0]))
    _vehicle(d, _fix(d, goal + [-0.2, -0.1, 0.0], 500))  # the nearest fix counts
    _vehicle(d, _fix(d, goal + [0.7, 0.7, 0.0], 1000))
    _vehicle(d, MissionItemReached(seq=2))
    assert d.cycle.at_goal() and not d.cycle.mission_over()


def test_mission_timeouts_run_on_the_vehicle_clock():
    """Against a vehicle whose clock runs x10 (a simulator's speed-up) each mission-protocol
    wait is a tenth as long, never below MIN_LINK_WAIT_S; at real time it is as configured."""
    d = _daemon()
    t = d.options.mission_timeouts
    assert d._mission_timeouts() == t  # no telemetry yet: real time
    _vehicle(d, Heartbeat())
    for i in range(20):  # 2 daemon seconds, 20 vehicle seconds
        msg = replace(_fix(d, (5.0, 5.0, 2.0), t_boot_ms=i * 1000),
                      src_system=d.vehicle.sysid, src_component=d.vehicle.compid)
        d.vehicle.update(msg, now_s=i * 0.1)
    assert abs(d.vehicle.time_scale - 10.0) < 1e-6
    fast = d._mission_timeouts()
    assert fast.response_s == max(t.response_s / 10.0, MIN_LINK_WAIT_S)
    assert fast.item_s == max(t.item_s / 10.0, MIN_LINK_WAIT_S)
    assert fast.operation_s < t.operation_s and fast.max_retries == t.max_retries
    assert d._mission_client().timeouts == fast


def test_mission_timeouts_in_lock_step_are_short_wall_waits():
    """In lock-step the simulation stands still while the daemon waits for the vehicle: a
    wait only costs wall time, so it is LOCKSTEP_LINK_WAIT_S at most."""
    d = Daemon(load_config(EXAMPLE), DaemonOptions(lockstep=True))
    t, got = d.options.mission_timeouts, d._mission_timeouts()
    assert got.response_s == min(t.response_s, LOCKSTEP_LINK_WAIT_S) < t.response_s
    assert got.item_s == min(t.item_s, LOCKSTEP_LINK_WAIT_S) < t.item_s
    assert got.max_retries == t.max_retries
