"""An upload whose final MISSION_ACK was lost timed out on the daemon's side, yet the vehicle
holds the whole mission (it does not ACK a repeated last item again). The daemon downloads,
and when the mission on board is the one it sent it finishes the swap (sets the current
item) instead of leaving the vehicle on whatever the new mission's seqs make of its old leg.
No MAVLink: the mission client is stood in for."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stealth_onboard.daemon.config import load_config
from stealth_onboard.daemon.mission_swap import SwapError, build_mission
from stealth_onboard.daemon.service import Daemon, DaemonOptions
from stealth_onboard.link.messages import MavAutopilot, MavMissionResult
from stealth_onboard.link.mission_client import MissionError, MissionTimeout

EXAMPLE = Path(__file__).resolve().parents[2] / "missions" / "daemon.example.yaml"


class _Client:
    def __init__(self, on_board):
        self.on_board = list(on_board)
        self.downloads = 0
        self.current: list[int] = []

    def download(self, timeouts=None):
        self.downloads += 1
        return list(self.on_board)

    def set_current(self, seq, timeouts=None):
        self.current.append(seq)


def _failure(cause: Exception) -> SwapError:
    try:
        try:
            raise cause
        except MissionError as exc:
            raise SwapError("upload", str(exc)) from exc
    except SwapError as err:
        return err


def _setup(on_board_route=None):
    d = Daemon(load_config(EXAMPLE), DaemonOptions())
    d.vehicle.autopilot = int(MavAutopilot.ARDUPILOTMEGA)  # home at seq 0
    route = np.array([[5.0, 5.0, 2.0], [9.0, 6.0, 2.5], [14.0, 12.0, 2.5], [25.0, 25.0, 2.0]])
    new = build_mission(route, d.origin, True)
    board = new if on_board_route is None else build_mission(on_board_route, d.origin, True)
    client = _Client(board.items)
    d._mission_client = lambda: client
    return d, new, client


def test_a_lost_final_ack_of_a_mission_on_board_finishes_the_swap():
    d, new, client = _setup()
    seq = d.cycle.finish_unacknowledged(_failure(MissionTimeout("upload", "9/9 items")), new,
                                         lambda: 2)
    assert seq == 2 and client.downloads == 1
    assert client.current == [2, 2]  # set current (twice on ArduPlane, as a swap does)


def test_another_mission_on_board_is_not_taken_for_the_one_sent():
    other = np.array([[5.0, 5.0, 2.0], [9.0, 6.0, 2.5], [14.0, 12.5, 2.5], [25.0, 25.0, 2.0]])
    d, new, client = _setup(on_board_route=other)  # one waypoint 500 m apart
    assert d.cycle.finish_unacknowledged(_failure(MissionTimeout("upload")), new, lambda: 1) is None
    assert client.downloads == 1 and client.current == []


def test_a_refused_upload_is_not_looked_for_on_board():
    d, new, client = _setup()
    refused = _failure(MissionError(MavMissionResult.DENIED, "upload"))
    assert d.cycle.finish_unacknowledged(refused, new, lambda: 1) is None
    assert client.downloads == 0 and client.current == []
