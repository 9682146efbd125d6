"""End to end: the vehicle process flies a mission uploaded by third-party MAVLink peers.

MAVSDK 4.1.0's ``MissionRaw`` client (native ctypes binding) and MAVProxy's ``wp`` module each
upload a mission and download it back identical; a watcher on a second link of the vehicle
sees MISSION_ITEM_REACHED for every item and a track (GLOBAL_POSITION_INT) within the
documented passing distance of every waypoint (guidance.passing_distance_bound_km, plus half
the telemetry sample spacing).

Timing: the vehicle loiters near its start until the upload is accepted (the time that takes
depends on the machine, not on the test); the route's first leg is long (about 10 km) so the
vehicle has converged onto it from wherever it was circling, as the passing bound assumes.
Streams the test does not need are switched off (SET_MESSAGE_INTERVAL) to keep the flood into
the test process small; closest approaches are measured to the polyline of the samples.
The turn at the first waypoint is measured from the position where the mission was accepted.
"""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sim.autopilot import waypoint_items
from sim.vehicle import AirframeLimits
from stealth_onboard.link.messages import (
    GlobalPositionInt,
    Heartbeat,
    MissionItemInt,
    MissionItemReached,
    StatusText,
)
from stealth_onboard.link.mission_client import MissionClient, MissionTimeouts
from stealth_onboard.scenario import load_scenario
from tests._peers import executable, module
from tests.sim._sim_helpers import (
    SIM_SCENARIO,
    passing_report,
    quiet_streams,
    sim_process,
    stop_process,
    track_km,
    watcher,
)

pytestmark = pytest.mark.sil  # starts processes (see tests/conftest.py)

SPEEDUP = 40.0
#: A first leg of about 20 km (convergence onto it from anywhere on the loiter circle near
#: the start, after at most a half turn), then turns of about 70, 65 and 40 deg.
E2E_ROUTE_KM = [(6.0, 26.0, 2.0), (11.0, 25.0, 2.2), (13.0, 30.0, 2.0), (17.0, 32.0, 2.0)]


def vehicle_args(peer_port, watch_port, flavour, speedup=SPEEDUP):
    return ["vehicle", "--scenario", str(SIM_SCENARIO), "--flavour", flavour,
            "--connect", f"udpout:127.0.0.1:{peer_port}",
            "--connect", f"udpout:127.0.0.1:{watch_port}",
            "--speedup", str(speedup), "-v"]


def check_flight(w, scenario, items, flavour, timeout_s=90.0):
    nav_seqs = [it.seq for it in items if not (flavour == "ardupilot" and it.seq == 0)]
    w.wait_for(lambda w: {m.seq for m in w.of(MissionItemReached)} >= set(nav_seqs), timeout_s,
               f"MISSION_ITEM_REACHED {nav_seqs}")
    reached = [m.seq for m in w.of(MissionItemReached)]
    assert reached == nav_seqs, reached
    with w._lock:
        accepted = next(t for t, m in w.messages if isinstance(m, StatusText)
                        and m.text.startswith("Mission accepted"))
    before = track_km(w.of(GlobalPositionInt, until=accepted), scenario)
    track = track_km(w.of(GlobalPositionInt, since=accepted), scenario)
    limits = AirframeLimits.from_vehicle_limits(scenario.limits)
    for i, d, bound in passing_report(track, E2E_ROUTE_KM, before[-1], limits):
        assert d <= bound, f"waypoint {i}: {d * 1000:.0f} m > {bound * 1000:.0f} m"


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_mavsdk_mission_raw_upload_download_and_flight(free_udp_port, tmp_path, flavour):
    mavsdk = module("mavsdk")
    from mavsdk.plugins.mission_raw import MissionItem as RawItem
    from mavsdk.plugins.mission_raw import MissionRaw

    scenario = load_scenario(SIM_SCENARIO)
    items = waypoint_items(scenario, E2E_ROUTE_KM, flavour)
    raw = [RawItem(seq=it.seq, frame=int(it.frame), command=int(it.command),
                   current=1 if it.seq == (1 if flavour == "ardupilot" else 0) else 0,
                   autocontinue=1, param1=0.0, param2=0.0, param3=0.0, param4=0.0,
                   x=round(it.lat_deg * 1e7), y=round(it.lon_deg * 1e7),
                   z=float(np.float32(it.alt_m)),  # float32 on the wire
                   mission_type=0) for it in items]
    peer, watch = free_udp_port(), free_udp_port()
    config = mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
    with watcher(f"udpin:127.0.0.1:{watch}") as w, mavsdk.Mavsdk(config) as gcs:
        assert gcs.add_any_connection(f"udpin://127.0.0.1:{peer}") == \
            mavsdk.ConnectionResult.SUCCESS
        with sim_process(vehicle_args(peer, watch, flavour), tmp_path / "vehicle.log"):
            w.wait_for(lambda w: w.of(Heartbeat), 30, "a heartbeat")
            quiet_streams(w, w.of(Heartbeat)[-1].src_system)
            system = gcs.first_autopilot(20.0)
            assert system is not None, "MAVSDK saw no autopilot"
            mission = MissionRaw(system)
            mission.upload_mission(raw)
            down = mission.download_mission()
            assert [str(a) for a in down] == [str(b) for b in raw]
            check_flight(w, scenario, items, flavour)


def write_wpl(path: Path, items: list[MissionItemInt]) -> None:
    lines = ["QGC WPL 110"]
    for it in items:
        lines.append("\t".join(str(v) for v in (
            it.seq, 0, int(it.frame), int(it.command), 0, 0, 0, 0,
            f"{it.lat_deg:.8f}", f"{it.lon_deg:.8f}", f"{it.alt_m:.3f}", 1)))
    path.write_text("\n".join(lines) + "\n")


def read_wpl(path: Path) -> list[list[float]]:
    rows = path.read_text().splitlines()[1:]
    return [[float(v) for v in r.split()] for r in rows if r.strip()]


def mavproxy(port: int, cmd: str, log: Path) -> subprocess.Popen:
    exe = executable("mavproxy.py")
    return subprocess.Popen(
        [sys.executable, str(exe), f"--master=udpin:127.0.0.1:{port}", "--daemon",
         "--non-interactive", "--no-state", "--default-modules=wp,misc", f"--cmd={cmd}"],
        cwd=log.parent, stdout=log.open("w"), stderr=subprocess.STDOUT)


def test_mavproxy_wp_upload_download_and_flight(free_udp_port, tmp_path):
    scenario = load_scenario(SIM_SCENARIO)
    items = waypoint_items(scenario, E2E_ROUTE_KM, "ardupilot")
    up_file, down_file = tmp_path / "up.txt", tmp_path / "down.txt"
    write_wpl(up_file, items)
    peer, watch = free_udp_port(), free_udp_port()
    with watcher(f"udpin:127.0.0.1:{watch}") as w, sim_process(
            vehicle_args(peer, watch, "ardupilot"), tmp_path / "vehicle.log"):
        w.wait_for(lambda w: w.of(Heartbeat), 30, "a heartbeat")
        quiet_streams(w, w.of(Heartbeat)[-1].src_system)
        # --cmd runs before a udpin link knows its peer: 'repeat add 2' delays (and repeats) it
        up = mavproxy(peer, f"repeat add 2 wp load {up_file}", tmp_path / "mavproxy_up.log")
        try:
            w.wait_for(lambda w: any(m.text.startswith("Mission accepted")
                                     for m in w.of(StatusText)), 30, "the MAVProxy upload")
        finally:
            stop_process(up)
        check_flight(w, scenario, items, "ardupilot")
        # Download with MAVProxy (a second instance) and with our client at full precision.
        down = mavproxy(peer, f"repeat add 2 wp save {down_file}", tmp_path / "mavproxy_dn.log")
        try:
            deadline = time.monotonic() + 30
            while not (down_file.exists() and len(read_wpl(down_file)) == len(items)):
                assert time.monotonic() < deadline, "MAVProxy saved no mission"
                time.sleep(0.2)
        finally:
            stop_process(down)
        got = read_wpl(down_file)
        sent = read_wpl(up_file)
        for a, b in zip(got, sent, strict=True):
            assert a[:8] == b[:8] and a[11] == b[11]
            # MAVProxy writes lat/lon with 6 decimals (MAVLINK-NOTES.md): compare to that
            assert a[8:10] == pytest.approx(b[8:10], abs=1e-6)
            assert a[10] == pytest.approx(b[10], abs=1e-3)
        hb = w.of(Heartbeat)[-1]
        client = MissionClient(w.conn, target_system=hb.src_system,
                               target_component=hb.src_component,
                               timeouts=MissionTimeouts(response_s=1.0, item_s=1.0))
        w.stop()  # the client reads the link itself now
        exact = client.download()
        for a, b in zip(exact, items, strict=True):
            assert (a.seq, a.frame, a.command) == (b.seq, b.frame, b.command)
            assert (a.lat_deg, a.lon_deg) == pytest.approx((b.lat_deg, b.lon_deg), abs=2e-7)
            assert math.isclose(a.alt_m, b.alt_m, abs_tol=1e-3)
