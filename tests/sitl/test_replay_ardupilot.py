"""`replay --autopilot ardupilot`: ArduPlane SITL flies the tests' scenario with the daemon on
its SERIAL1, a pop-up is answered and the swapped mission flown to the goal.

One replay for the module (about 70 s of wall time at x10). Judged on what ArduPlane
itself reported: its GLOBAL_POSITION_INT and ATTITUDE, its MISSION_ACKs in the daemon's tlog,
and the mission downloaded from it after the flight.
"""

from __future__ import annotations

import pytest

from sim.replay import ReplayOptions, replay
from stealth_onboard.link.messages import MavMissionResult, MissionAck, MissionCount
from stealth_onboard.link.tlog import read_tlog
from stealth_onboard.mission.qgc_wpl import read_wpl
from tests.sitl._sitl_helpers import SCENARIO_YAML

pytestmark = [pytest.mark.sitl, pytest.mark.slow, pytest.mark.timeout(600)]

ROLL_ALLOWANCE_DEG = 2.0
"""|roll| in ATTITUDE may exceed the scenario's limit by this much (the issue's contract; the
bank limit set on ArduPlane is the replay's margin below it)."""


@pytest.fixture(scope="module")
def flight(arduplane_bin, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ap_replay")
    sc = tmp / "sitl_test.yaml"
    sc.write_text(SCENARIO_YAML)
    tlog = tmp / "daemon.tlog"
    report = replay(sc, ReplayOptions(autopilot="ardupilot", ardupilot_bin=arduplane_bin,
                                      speedup=10.0, tlog=tlog, workdir=tmp / "work"))
    return report, tlog, tmp / "work"


def test_flies_to_the_goal_on_the_airframe_it_states(flight):
    report, _, _ = flight
    d = report.to_dict()
    assert d["reached_goal"], {k: d[k] for k in ("flight_time_s", "workdir")}
    assert d["daemon_exit_code"] == 0
    assert d["autopilot"] == "ardupilot"
    af = d["airframe"]
    assert af["model"] == "plane-jet" and af["cruise_m_s"] == 40.0
    assert af["time_scale"] == pytest.approx(1.0)
    # the daemon set ArduPlane's bank limit to the margin below the scenario's
    assert af["set_roll_limit_deg"] == pytest.approx(af["roll_limit_deg"])
    assert d["p_h"] < 0.5, d["p_h"]
    assert d["wall"]["elapsed_s"] > 30.0  # the climb alone takes longer


def test_every_popup_is_answered_by_an_accepted_upload(flight):
    report, _, _ = flight
    d = report.to_dict()
    assert d["uploads_ok"] >= 2 and d["uploads_failed"] == 0, d
    assert [p["id"] for p in d["popups"]] == ["P1"]
    for pop in d["popups"]:
        assert pop["trigger_s"] is not None and pop["uploads_before_next"] >= 1, pop


def test_every_upload_ends_in_mission_ack_accepted(flight):
    report, tlog, _ = flight
    frames = [m for _, m in read_tlog(tlog)]
    counts = [m for m in frames if isinstance(m, MissionCount) and m.src_component == 195]
    acks = [m for m in frames if isinstance(m, MissionAck)
            and (m.src_system, m.src_component) == (1, 1) and m.target_component == 195]
    accepted = [a for a in acks if a.result == MavMissionResult.ACCEPTED]
    # ArduPlane answers every upload with a final ACK; INVALID_SEQUENCE answers a duplicate
    # item and is not final; nothing else may appear
    assert len(accepted) >= report.uploads_ok >= 2
    assert len(counts) == report.uploads_ok, "an upload that was not accepted"
    assert {int(a.result) for a in acks} <= {MavMissionResult.ACCEPTED,
                                            MavMissionResult.INVALID_SEQUENCE}


def test_the_mission_on_arduplane_is_the_last_one_uploaded(flight):
    import json

    _, _, work = flight
    on_board = json.loads((work / "autopilot-at-end.json").read_text())["mission"]
    last = sorted((work / "missions").glob("upload-*-ok.waypoints"))[-1]
    # item 0: ArduPlane's home on board, the frame's origin in the record
    sent, got = read_wpl(last)[1:], on_board[1:]
    assert len(got) == len(sent)
    for g, s in zip(got, sent, strict=True):
        assert g[3] == pytest.approx(s.lat_deg, abs=2e-7)
        assert g[4] == pytest.approx(s.lon_deg, abs=2e-7)


def test_roll_from_attitude_stays_within_the_limit(flight):
    report, _, _ = flight
    limit = report.airframe["judged_roll_limit_deg"]
    assert report.max_roll_deg > report.airframe["roll_limit_deg"] - 10.0  # it did turn
    assert report.max_roll_deg <= limit + ROLL_ALLOWANCE_DEG, report.max_roll_deg
    assert [v for v in report.violations if v["kind"] != "roll"] == []


MONITOR_PASS_S = 0.5  # a pass of sim/replay.py's monitor loop: link.pump(0.2) and its work


def test_the_daemon_answers_the_popup_at_real_time(flight):
    """The replay runs ArduPlane at real time from just before P1's trigger until the daemon
    has answered it (``sim.ardupilot.PopupPacer``): one stretch, covering the trigger, ended
    by the daemon's answer (not by the pacer's 60 s wall bound), lasting about as long in
    wall time as in autopilot time. The plane flew meanwhile what it would on a real
    aircraft."""
    from sim.ardupilot import PopupPacer

    report, _, _ = flight
    windows = report.airframe["realtime_windows"]
    assert len(windows) == 1, windows
    t_from, t_to, wall_s = windows[0]
    pop = report.popups[0]
    # the window's ends are the scenario times of the latest fix the replay's monitor loop had
    # read (it pumps the link 0.2 s per pass): the answer can come within a pass of the
    # trigger, and the fix read then be up to a pass older (seen: 89.984 for a 90.0 trigger)
    assert t_from <= pop["trigger_s"] < t_to + MONITOR_PASS_S, (windows, pop)
    assert wall_s < PopupPacer.MAX_WALL_S, windows
    assert wall_s >= 0.5 * (t_to - t_from), windows
