"""A goal taken from the vehicle's mission survives a lost start-up download: the cycle
downloads again until the mission arrives (no MAVLink: the download is stood in for)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from stealth_onboard.daemon.config import load_config
from stealth_onboard.daemon.mission_swap import VehicleMission
from stealth_onboard.daemon.service import Daemon, DaemonOptions

EXAMPLE = Path(__file__).resolve().parents[2] / "missions" / "daemon.example.yaml"


def test_a_lost_start_up_download_is_tried_again_for_the_goal(monkeypatch):
    cfg = load_config(EXAMPLE)
    cfg = dataclasses.replace(cfg, goal=None)  # the goal comes from the vehicle's mission
    d = Daemon(cfg, DaemonOptions())
    goal = np.array([20.0, 22.0, 2.0])
    mission = VehicleMission(items=(), waypoints_km=np.array([[10.0, 10.0, 2.0], goal]),
                             first_seq=1)
    answers = [None, None, mission]  # the download lost twice on the link, then whole
    calls = []

    def load_mission(origin):
        calls.append(origin)
        return answers.pop(0)

    monkeypatch.setattr(d.handshake, "load_mission", load_mission)
    d.cycle.vehicle = SimpleNamespace(alive=lambda now: True, has_position=False)
    d.cycle.was_alive = True
    for t in range(5):
        d.cycle.run(float(t))
    assert len(calls) == 3  # once per cycle until it came, then no more
    assert d.mission is mission
    np.testing.assert_allclose(d.config.goal.xyz_km, goal)
