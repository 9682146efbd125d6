"""Shared pieces of the sim tests: start a sim process, watch a MAVLink link, check a track."""

from __future__ import annotations

import atexit
import contextlib
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sim.guidance import passing_distance_bound_km, turn_angle_rad
from sim.vehicle import AirframeLimits
from stealth_onboard.geo import geodetic_to_enu_km
from stealth_onboard.link.connection import Connection, HeartbeatSender
from stealth_onboard.link.messages import (
    GlobalPositionInt,
    Heartbeat,
    MavComponent,
    MavType,
    Message,
)
from stealth_onboard.scenario import Scenario

REPO = Path(__file__).resolve().parents[2]


def scenario_yaml(max_pitch_deg: float = 60.0,
                  popup_trigger: str = "{at_time_s: 50, within_range_km: 5}") -> str:
    """The sim tests' own scenario (the layout of missions/scenario1.yaml, fixed here so that
    tuning the paper scenarios does not move the tests): start (5, 5, 2) km toward the goal
    (25, 25, 2), 500 km/h, bank limit 45 deg, three known radars and pop-up T4 at (15, 10)."""
    return f"""
name: sim_test
origin: {{lat_deg: -35.3632621, lon_deg: 149.1652374, alt_m: 584.0}}
region: {{x_km: [0, 25], y_km: [0, 25], z_km: [0, 3]}}
start: {{x_km: 5, y_km: 5, z_km: 2}}
goal: {{x_km: 25, y_km: 25, z_km: 2, radius_km: 0.5}}
vehicle: {{speed_km_h: 500, max_heading_change_deg: 60, max_pitch_deg: {max_pitch_deg},
          max_roll_deg: 45}}
rcs: {{model: ellipsoid, a_m: 0.3172, b_m: 0.1784, c_m: 1.003}}
threats:
  - {{id: T1, x_km: 8, y_km: 10, z_km: 0, c1: 1.5, c2: 6.25e-18}}
  - {{id: T2, x_km: 13, y_km: 18, z_km: 0, c1: 1.5, c2: 6.25e-18}}
  - {{id: T3, x_km: 15, y_km: 15, z_km: 0, c1: 1.5, c2: 6.25e-18}}
  - {{id: T4, x_km: 15, y_km: 10, z_km: 0, c1: 1.5, c2: 6.25e-18, kind: popup,
     trigger: {popup_trigger}}}
"""


def write_scenario(path: Path, **kw) -> Path:
    path.write_text(scenario_yaml(**kw))
    return path


_DIR = Path(tempfile.mkdtemp(prefix="sim_tests_"))
atexit.register(shutil.rmtree, _DIR, True)
SIM_SCENARIO = write_scenario(_DIR / "sim_test.yaml")

#: A route from scenario 1's start (5, 5, 2) km, first leg along the start course (to the
#: goal), then turns of about 56 deg right, 63 deg left, 40 deg right, with altitude changes.
ROUTE_KM = [(9.0, 9.0, 2.0), (14.0, 8.0, 2.2), (18.0, 13.0, 2.0), (22.0, 14.0, 2.0)]


@contextlib.contextmanager
def sim_process(args: list[str], log_path: Path) -> Iterator[subprocess.Popen]:
    """``python -m sim ARGS`` as a child process; SIGTERM (then kill) when the block ends."""
    log = open(log_path, "w")  # noqa: SIM115 - closed below
    proc = subprocess.Popen([sys.executable, "-m", "sim", *args], cwd=REPO, stdout=log,
                            stderr=subprocess.STDOUT, env=dict(os.environ))
    try:
        yield proc
    finally:
        stop_process(proc)
        log.close()


def stop_process(proc: subprocess.Popen) -> None:
    """Stop a child that may still run: SIGCONT (a test may have paused it), SIGTERM, and
    SIGKILL if it has not exited within 10 s."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGCONT)
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


@dataclass
class Watcher:
    """Receives everything on one link in a thread (and beats at 2 Hz as a GCS)."""

    conn: Connection
    messages: list[tuple[float, Message]] = field(default_factory=list)
    _stop: threading.Event = field(default_factory=threading.Event)
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _thread: threading.Thread | None = None

    def start(self) -> Watcher:
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        beat = HeartbeatSender(self.conn, Heartbeat(type=MavType.GCS), period_s=0.5)
        while not self._stop.is_set():
            with contextlib.suppress(OSError):
                beat.tick()
            got = self.conn.poll()
            if got:
                now = time.monotonic()
                with self._lock:
                    self.messages.extend((now, m) for m in got)
            else:
                time.sleep(0.002)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5)

    def of(self, cls: type, since: float = 0.0, until: float = math.inf) -> list:
        """Messages of ``cls`` received between ``since`` and ``until`` (monotonic s)."""
        with self._lock:
            return [m for t, m in self.messages if isinstance(m, cls) and since <= t <= until]

    def wait_for(self, pred: Callable[[Watcher], bool], timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not pred(self):
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
            time.sleep(0.02)


@contextlib.contextmanager
def watcher(url: str, sysid: int = 250) -> Iterator[Watcher]:
    conn = Connection(url, source_system=sysid, source_component=MavComponent.MISSIONPLANNER)
    w = Watcher(conn).start()
    try:
        yield w
    finally:
        w.stop()
        conn.close()


def track_km(positions: list[GlobalPositionInt], scenario: Scenario) -> np.ndarray:
    if not positions:
        return np.zeros((0, 3))
    lat = np.array([p.lat_deg for p in positions])
    lon = np.array([p.lon_deg for p in positions])
    alt = np.array([p.alt_m for p in positions])
    x, y, z = geodetic_to_enu_km(lat, lon, alt, scenario.origin)
    return np.column_stack([x, y, z])


def closest_approach_km(track: np.ndarray, point) -> float:
    """Distance from ``point`` to the polyline through the track samples (so a lost or coarse
    telemetry sample does not inflate it), km."""
    p = np.asarray(point, dtype=float)
    if len(track) == 1:
        return float(np.linalg.norm(track[0] - p))
    a, b = track[:-1], track[1:]
    ab = b - a
    den = np.einsum("ij,ij->i", ab, ab)
    f = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.where(den > 0, den, 1.0), 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + ab * f[:, None] - p, axis=1)))


def passing_report(track: np.ndarray, route_km, start_km, limits: AirframeLimits,
                   ) -> list[tuple[int, float, float]]:
    """(index, closest approach km, bound km) per waypoint of ``route_km`` flown from
    ``start_km`` (the bound of :func:`sim.guidance.passing_distance_bound_km`)."""
    pts = [tuple(start_km), *[tuple(p) for p in route_km]]
    out = []
    for i, w in enumerate(route_km):
        d = closest_approach_km(track, w)
        th = turn_angle_rad(pts[i], pts[i + 1], pts[i + 2]) if i + 2 < len(pts) else 0.0
        out.append((i, d, passing_distance_bound_km(th, limits)))
    return out


def quiet_streams(w: Watcher, target_system: int, names=("ATTITUDE", "VFR_HUD", "SYS_STATUS"),
                  ) -> None:
    """Ask the vehicle to stop streams a test does not need (SET_MESSAGE_INTERVAL -1): at a
    high speed-up the flood can overflow the test's socket buffer when the machine is busy."""
    from sim.autopilot import MSG_ID
    from stealth_onboard.link.messages import set_message_interval

    for name in names:
        w.conn.send(set_message_interval(target_system=target_system, target_component=1,
                                         message_id=MSG_ID[name], interval_s=None))


def max_abs_deg(values) -> float:
    return math.degrees(max((abs(v) for v in values), default=0.0))
