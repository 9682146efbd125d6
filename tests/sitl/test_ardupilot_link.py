"""The daemon against ArduPlane SITL on its companion port: the bank limit and cruise speed
read and set, and a mission upload cut in the middle of its transfer.

One SITL for the module (the plane-jet, x10): airborne at the tests' scenario start, flying
the operator's straight mission. Each test runs the daemon (`stealth-onboard run`, its own
process, as in a replay) on SERIAL1 through a UDP relay and stops it by its PID; the SITL is
stopped by its PID at the end, also when a test fails. The cut test runs
first: it needs the plane on the operator's first leg, with R1 ahead.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sim import ardupilot as ap
from sim.replay import ReplayOptions, daemon_config_for, free_udp_port
from stealth_onboard.link.connection import Connection
from stealth_onboard.mission.qgc_wpl import read_wpl
from stealth_onboard.scenario import load_scenario
from tests.sitl._sitl_helpers import SCENARIO_YAML, CuttingRelay

pytestmark = [pytest.mark.sitl, pytest.mark.slow, pytest.mark.timeout(600)]

SPEEDUP = 10.0
REPO = Path(__file__).resolve().parents[2]


class Plane:
    """The module's SITL, its monitor link and the companion port's relay."""

    def __init__(self, binary: Path, tmp: Path) -> None:
        (tmp / "sc.yaml").write_text(SCENARIO_YAML)
        self.sc = load_scenario(tmp / "sc.yaml")
        self.tmp = tmp
        self.airframe = ap.AIRFRAMES["plane-jet"]
        self.p_monitor, self.p_serial1 = free_udp_port(), free_udp_port()
        self.conn = Connection(f"udpin:127.0.0.1:{self.p_monitor}", source_system=250,
                               source_component=190)
        self.link = ap.GroundLink(self.conn)
        self.sitl = ap.SitlProcess(binary, self.airframe, ap.home_of(self.sc), tmp / "ap",
                                   SPEEDUP, {0: f"udpclient:127.0.0.1:{self.p_monitor}",
                                             1: f"udpclient:127.0.0.1:{self.p_serial1}"})

    def fly_operator_mission(self) -> list:
        ap.get_airborne(self.link, self.sc, self.airframe)
        items = ap.straight_items(self.sc)
        client = self.link.mission_client()
        client.upload(items)
        client.set_current(1)
        self.link.wait(lambda: self.link.mission_seq == 1, 30.0, "MISSION_CURRENT 1")
        # past the start, as the replay hands over: from the approach, 2 km from the region's
        # corner, a first plan was once INFEASIBLE and the daemon had not uploaded 60 s later
        start, u = np.asarray(self.sc.start_km), ap.course_unit(self.sc)
        self.link.wait(lambda: np.dot(ap.local_km(self.sc, self.link.position) - start, u)
                       >= 0.0, 200.0, "the plane at the start")
        return items

    def download(self) -> list:
        return self.link.mission_client().download()

    def daemon(self, name: str, max_roll_deg: float, companion_port: int) -> Daemon:
        lim = self.sc.limits
        limits = type(lim)(speed_m_s=self.airframe.cruise_m_s,
                           max_heading_change_deg=lim.max_heading_change_deg,
                           max_pitch_deg=self.airframe.pitch_limit_deg,
                           max_roll_deg=max_roll_deg)
        work = self.tmp / name
        work.mkdir()
        cfg = daemon_config_for(self.sc, companion_port, ReplayOptions(), work, limits=limits)
        known = [{"id": t.id, "x_km": t.x_km, "y_km": t.y_km, "z_km": t.z_km, "c1": t.c1,
                  "c2": t.c2} for t in self.sc.threats if not t.popup]
        (work / "threats.yaml").write_text(json.dumps({"threats": known}))
        return Daemon(work, [sys.executable, "-m", "stealth_onboard.cli", "-v", "run",
                             "--config", str(cfg), "--threats", str(work / "threats.yaml"),
                             "--summary", str(work / "summary.json")])


class Daemon:
    """``stealth-onboard run`` as a child process (log and summary in ``work``), stopped by
    its PID with SIGTERM (SIGKILL after 20 s) on exit."""

    def __init__(self, work: Path, argv: list[str]) -> None:
        self.work, self.argv = work, argv
        self.proc: subprocess.Popen | None = None

    def __enter__(self) -> Daemon:
        self._log = open(self.work / "daemon.log", "w")
        self.proc = subprocess.Popen(self.argv, cwd=REPO, stdout=self._log,
                                     stderr=subprocess.STDOUT, start_new_session=True)
        return self

    def log_has(self, *texts: str) -> bool:
        """Each of ``texts`` in the log, in this order."""
        log_text, at = (self.work / "daemon.log").read_text(errors="replace"), 0
        for t in texts:
            at = log_text.find(t, at)
            if at < 0:
                return False
        return True

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def summary(self) -> dict:
        return json.loads((self.work / "summary.json").read_text())

    def __exit__(self, *exc) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(20.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5.0)
        self._log.close()


@pytest.fixture(scope="module")
def plane(arduplane_bin, tmp_path_factory):
    p = Plane(arduplane_bin, tmp_path_factory.mktemp("ap_link"))
    try:
        p.sitl.start()
        p.stock_roll_limit_deg = p.link.get_param("ROLL_LIMIT_DEG")
        p.operator_items = p.fly_operator_mission()
        yield p
    finally:
        p.sitl.stop()
        p.conn.close()


def _wait(plane: Plane, cond, autopilot_s: float, what: str) -> None:
    plane.link.wait(cond, autopilot_s, what, wall_s=autopilot_s / SPEEDUP * 4 + 60.0)


def test_upload_cut_mid_transfer_leaves_a_whole_mission(plane):
    """The daemon's first swap (R1-R3 lie on the operator's straight line) is cut after three
    MISSION_ITEM_INTs for 5 s of wall time (50 s of autopilot time at x10: ArduPlane gives up
    on a transfer after 8). ArduPlane writes in place: downloaded on SERIAL0 during the cut,
    it holds a mix of the two missions (the cut upload's first items, then the operator's).
    Once the link is back the daemon leaves a whole mission there: one of those it uploaded
    and saw accepted, or the operator's, and the one it believes is there."""
    relay = CuttingRelay(plane.p_serial1, free_udp_port(), after_items=3, min_count=4,
                         cut_s=5.0).start()
    assert plane.link.mission_seq == 1  # the first test: still on the operator's first leg
    try:
        d = plane.daemon("cut", 40.0, relay.to[1])
        # real time until the daemon's first upload is cut, as the replay hands over: its
        # start and first route take wall seconds (18 on a loaded machine), and at x10 the
        # plane had passed the radars by then; x10 for the cut itself, so that ArduPlane
        # gives up on the transfer within 0.8 s of wall time
        plane.link.set_param("SIM_SPEEDUP", 1.0)
        with d:
            _wait(plane, lambda: relay.cut_at is not None or not d.alive(), 120.0,
                  "an upload to cut")
            cut_boot_s = plane.link.boot_s
            plane.link.set_param("SIM_SPEEDUP", SPEEDUP)
            assert relay.cut_at is not None, "the daemon ended before uploading"
            # ArduPlane gives up on an upload 8 s (its clock) after the last item: what it
            # holds then, read on SERIAL0 while the companion link is still cut
            _wait(plane, lambda: plane.link.boot_s > cut_boot_s + 10.0 or not relay.cutting(),
                  30.0, "ArduPlane's upload timeout")
            assert relay.cutting(), "the cut ended before ArduPlane gave up (a slow SITL)"
            during = plane.download()
            _wait(plane, lambda: not relay.cutting() and (
                d.log_has("event=upload_failed", "event=upload_ok") or not d.alive()), 900.0,
                "an accepted upload after the cut")
            time.sleep(1.0)
        assert relay.items_before_cut == 3
        summary = d.summary()
        assert summary["uploads_failed"] >= 1 and summary["uploads_ok"] >= 1, summary
        got = plane.download()
    finally:
        relay.stop()
    whole = [[(m.lat_deg, m.lon_deg) for m in plane.operator_items[1:]]]
    records = sorted((plane.tmp / "cut" / "missions").glob("upload-*-ok.waypoints"))
    for rec in records:
        whole.append([(m.lat_deg, m.lon_deg) for m in read_wpl(rec)[1:]])
    on_board = [(m.lat_deg, m.lon_deg) for m in got[1:]]

    def same(a, b) -> bool:
        return len(a) == len(b) and all(abs(p[0] - q[0]) < 2e-7 and abs(p[1] - q[1]) < 2e-7
                                        for p, q in zip(a, b, strict=True))

    assert any(same(on_board, w) for w in whole), (on_board, whole)
    # and it is the daemon's last accepted upload: what it flies by
    assert same(on_board, whole[-1])
    # during the cut ArduPlane held neither: MISSION_COUNT truncates, each item is written
    # as it arrives, so the first items of the cut upload stand before the operator's rest
    cut = [(m.lat_deg, m.lon_deg) for m in read_wpl(sorted(
        (plane.tmp / "cut" / "missions").glob("upload-*-failed.waypoints"))[0])]
    operator = [(m.lat_deg, m.lon_deg) for m in plane.operator_items]
    mid = [(m.lat_deg, m.lon_deg) for m in during]
    k = relay.items_before_cut  # seq 0 .. k - 1 reached ArduPlane
    assert len(mid) == min(len(cut), len(operator)), (mid, cut, operator)
    assert same(mid[1:], cut[1:k] + operator[k:len(mid)]), (mid, cut, operator)
    assert not same(mid[1:], operator[1:]) and not same(mid[1:], cut[1:])


def test_bank_limit_and_cruise_speed_read_and_set(plane):
    """policy ``set``: the daemon reads ROLL_LIMIT_DEG, sets it to its own limit and ArduPlane
    reports the new value; AIRSPEED_CRUISE is what the airframe cruises at (the speed the
    replay gives the daemon). Runs after the cut test, whose daemon set 40."""
    assert plane.stock_roll_limit_deg == pytest.approx(plane.airframe.stock_roll_limit_deg)
    before = plane.link.get_param("ROLL_LIMIT_DEG")
    assert before != pytest.approx(35.0)
    assert plane.link.get_param("AIRSPEED_CRUISE") == pytest.approx(
        plane.airframe.cruise_m_s)
    # the daemon straight on the companion port (no relay)
    relay = CuttingRelay(plane.p_serial1, free_udp_port(), min_count=10 ** 6).start()
    try:
        d = plane.daemon("params", 35.0, relay.to[1])
        with d:
            _wait(plane, lambda: d.log_has("event=goal ") or not d.alive(), 300.0,
                  "the daemon's start")
            time.sleep(0.5)
        summary = d.summary()
        assert summary["bank_limit_deg"] == pytest.approx(35.0)
        assert summary["cruise_speed_m_s"] == pytest.approx(plane.airframe.cruise_m_s)
        assert plane.link.get_param("ROLL_LIMIT_DEG") == pytest.approx(35.0)
    finally:
        relay.stop()


def _first_leg_xtrack_m(plane: Plane, restart_leg: bool) -> tuple[float, float]:
    """Mission A (a waypoint 1.5 km ahead, then 12 km on) flown until its first waypoint is
    reached, then mission B, whose first waypoint lies 1 km ahead and 4 km to the left (short
    of the finish line of the leg from A's second waypoint, past which ArduPlane starts a leg
    at the plane), made current by the daemon's swap (``restart_leg``) or by one
    DO_SET_MISSION_CURRENT: ``(|xtrack| m, |nav bearing - bearing to B1| deg)`` from
    NAV_CONTROLLER_OUTPUT 2 autopilot seconds after the swap."""
    from stealth_onboard.daemon.mission_swap import build_mission, swap_mission
    from stealth_onboard.link.messages import MavCmd, MavResult, RawMessage

    link, sc = plane.link, plane.sc
    nav: dict = {}

    def take(m) -> None:
        if isinstance(m, RawMessage) and m.type == "NAV_CONTROLLER_OUTPUT":
            nav.update(m.fields, t=link.boot_s)

    link.on_message = take
    link.stream(62, 10.0)  # NAV_CONTROLLER_OUTPUT
    client = link.mission_client()
    home = ap.home_of(sc)[:3]

    def route(*offsets) -> np.ndarray:
        p = ap.local_km(sc, link.position)
        c = math.atan2(link.position.vx_m_s, link.position.vy_m_s)
        u, n = np.array([math.cos(c), math.sin(c)]), np.array([-math.sin(c), math.cos(c)])
        pts = [p] + [np.r_[p[:2] + a * u + s * n, sc.start_km[2]] for a, s in offsets]
        return np.array(pts)

    try:
        a = build_mission(route((1.5, 0.0), (12.0, 0.0)), sc.origin, True, home)
        swap_mission(client, a, 1, skip_seq0=True)
        link.mission_seq = None  # the client took the MISSION_CURRENTs of the swap
        _wait(plane, lambda: link.mission_seq == 2, 120.0, "mission A's first waypoint")
        b_route = route((1.0, 4.0), (2.0, 10.0))
        b = build_mission(b_route, sc.origin, True, home)
        if restart_leg:  # the daemon's swap on ArduPilot
            swap_mission(client, b, 1, skip_seq0=True, restart_leg=True)
        else:  # one DO_SET_MISSION_CURRENT, sent once (a retry would be a second one)
            client.upload(b.items)
            assert link.command(MavCmd.DO_SET_MISSION_CURRENT, 1.0,
                                autopilot_s=60.0) == MavResult.ACCEPTED
        t0 = link.boot_s
        _wait(plane, lambda: nav.get("t", 0.0) > t0 + 2.0, 20.0, "NAV_CONTROLLER_OUTPUT")
        here, b1 = ap.local_km(sc, link.position), b_route[1]
        to_b1 = math.degrees(math.atan2(b1[0] - here[0], b1[1] - here[1]))
        off = abs((float(nav["nav_bearing"]) - to_b1 + 180.0) % 360.0 - 180.0)
        return abs(float(nav["xtrack_error"])), off
    finally:
        link.on_message = None


def test_swapped_mission_first_leg_flown_from_the_plane(plane):
    """ArduPlane cross-tracks the leg to an item set current by MAV_CMD_DO_SET_MISSION_CURRENT
    from its previous target once it has reached a waypoint since the last set-current
    (``swap_mission``'s ``restart_leg``): with one set-current the swapped mission's first
    leg is the line from mission A's old target, kilometres from the plane; with the daemon's
    second one (what it does on ArduPilot) it starts at the plane, which heads for the first
    waypoint as the route was priced. Runs last: it replaces the mission.

    The single set-current is flown first to show what the second one is for; whether
    ArduPlane shows it depends on its timing (it once gave 0 m on a loaded CI machine), so
    it is reported, not asserted: the assertions are on the daemon's swap."""
    xt_once, _ = _first_leg_xtrack_m(plane, restart_leg=False)
    print(f"one set-current: first-leg cross-track {xt_once:.0f} m (4066 m seen at idle)")
    xt, off = _first_leg_xtrack_m(plane, restart_leg=True)
    assert xt < 100.0, xt
    assert off < 15.0, off
