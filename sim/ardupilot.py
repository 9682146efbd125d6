"""ArduPilot Plane SITL for the replay and the tests: the binary, its airframes, its process
and a ground-station link that gets it airborne and on course at a scenario's start.

- :func:`resolve_binary`: ``--ardupilot-bin``, else ``STEALTH_ONBOARD_ARDUPILOT_BIN``, else
  ``<repo>/../shared/ardupilot/arduplane`` (the binary is never part of the project).
- :data:`AIRFRAMES` / :func:`choose_airframe`: the ``plane`` trainer (22 m/s) or the
  ``plane-jet`` (40 m/s), with the stock figures the replay states in its report.
- :class:`SitlProcess`: one ``arduplane`` in a scratch folder (``--wipe``, the stock parameter
  files plus ours, ``--home``, a free ``--instance``, every SERIAL port a UDP client on
  127.0.0.1), started by the process that owns it and stopped by its PID.
- :class:`GroundLink`: the replay's own MAVLink link to it (parameters, commands, missions,
  waits on the autopilot's clock ``time_boot_ms``, not on wall time).
- :func:`takeoff_items` / :func:`get_airborne`: home, NAV_TAKEOFF, NAV_LOITER_TO_ALT at an
  approach point behind the start, then the start on the start course; armed, AUTO.

Every waiting limit here is in autopilot seconds: at ``--speedup`` 20 a busy machine may run
the SITL slower than asked, and the autopilot's own clock is what its timers use.
"""

from __future__ import annotations

import logging
import math
import os
import signal
import socket
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stealth_onboard.geo import enu_km_to_geodetic, geodetic_to_enu_km
from stealth_onboard.link.errors import LinkTimeout
from stealth_onboard.link.messages import (
    CommandAck,
    CommandLong,
    GlobalPositionInt,
    Heartbeat,
    HomePosition,
    MavCmd,
    MavFrame,
    MavResult,
    Message,
    MissionCurrent,
    MissionItemInt,
    ParamRequestRead,
    ParamSet,
    ParamValue,
    RawMessage,
    StatusText,
    set_message_interval,
)
from stealth_onboard.scenario import Scenario

log = logging.getLogger(__name__)

BIN_ENV = "STEALTH_ONBOARD_ARDUPILOT_BIN"
REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_BIN = REPO_ROOT.parent / "shared" / "ardupilot" / "arduplane"

PLANE_MODE_AUTO = 10
"""ArduPilot Plane custom_mode of AUTO."""
MAV_CMD_NAV_LOITER_TO_ALT = 31


class ArduPilotError(Exception):
    """The SITL could not be started or flown as asked: the message says what and where."""


def resolve_binary(option: str | Path | None = None) -> Path:
    """The ArduPlane SITL binary: ``option``, else ``$STEALTH_ONBOARD_ARDUPILOT_BIN``, else
    ``<repo>/../shared/ardupilot/arduplane``. Not checked for existence (see
    :func:`check_binary`)."""
    if option:
        return Path(option).expanduser().resolve()
    env = os.environ.get(BIN_ENV)
    if env:
        return Path(env).expanduser().resolve()
    return DEFAULT_BIN


def check_binary(path: Path) -> Path:
    """``path`` if it is an executable file, else :class:`ArduPilotError` naming it."""
    if not path.is_file():
        raise ArduPilotError(f"ArduPlane SITL binary not found: {path} (give --ardupilot-bin "
                             f"or set {BIN_ENV})")
    if not os.access(path, os.X_OK):
        raise ArduPilotError(f"ArduPlane SITL binary is not executable: {path}")
    return path


@dataclass(frozen=True)
class Airframe:
    """One ArduPilot SITL model, with the figures of its stock parameter files."""

    model: str
    parm_files: tuple[str, ...]  # beside the binary, loaded in this order
    cruise_m_s: float  # AIRSPEED_CRUISE
    stock_roll_limit_deg: float  # ROLL_LIMIT_DEG of the parameter files
    pitch_limit_deg: float  # the flight-path angle TECS holds both ways: the planner's pitch
    takeoff_alt_m: float  # NAV_TAKEOFF altitude (relative), before the climb in a loiter
    loiter_radius_m: float  # WP_LOITER_RAD
    approach_km: float  # the climb loiter lies this far behind the start on its course
    speedup: float  # default --speedup of a replay with this airframe
    params: tuple[tuple[str, float], ...] = ()  # ours, after the stock files

    def describe(self) -> dict:
        return {"model": self.model, "cruise_m_s": self.cruise_m_s,
                "stock_roll_limit_deg": self.stock_roll_limit_deg,
                "pitch_limit_deg": self.pitch_limit_deg, "params": dict(self.params)}


JET_ROLL_TUNING = (("RLL2SRV_TCONST", 0.5), ("RLL2SRV_RMAX", 30.0))
"""The jet's roll loop, slowed: with the stock SITL tuning (plane.parm's 0.25 s, 70 deg/s) it
banked 22-24 deg beyond ROLL_LIMIT_DEG in every turn of 60-120 deg
(benchmarks/bench_ardupilot_overshoot.py); a real aircraft's roll loop is tuned (AUTOTUNE)."""

AIRFRAMES: dict[str, Airframe] = {
    # pitch: asin(TECS_SINK_MAX / cruise), the lesser of climb and sink (5 and 5 m/s stock:
    # 13 deg; the jet 15 and 8.5 m/s: 12 deg); a route planned steeper arrives high
    "plane": Airframe("plane", ("plane.parm",), 22.0, 65.0, 13.0, 100.0, 80.0, 1.5, 20.0),
    "plane-jet": Airframe("plane-jet", ("plane.parm", "plane-jet.parm"), 40.0, 70.0, 12.0,
                          150.0, 180.0, 2.5, 2.0, JET_ROLL_TUNING),
}


def choose_airframe(speed_m_s: float, name: str | None = None) -> Airframe:
    """``name`` if given, else the model whose cruise speed is nearest to ``speed_m_s`` in
    ratio (the trainer below about 30 m/s, the jet above: every 400-700 km/h scenario)."""
    if name:
        if name not in AIRFRAMES:
            raise ArduPilotError(f"unknown ArduPilot airframe {name!r}: one of "
                                 f"{', '.join(AIRFRAMES)}")
        return AIRFRAMES[name]
    return min(AIRFRAMES.values(), key=lambda a: abs(math.log(speed_m_s / a.cruise_m_s)))


def _port_free(port: int, kind: int) -> bool:
    with socket.socket(socket.AF_INET, kind) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_instance(first: int = 1, last: int = 60) -> int:
    """A SITL ``--instance`` whose own ports (TCP 5760 + 10 N ... 5763 + 10 N, UDP RC input
    5501 + 10 N and the simulator's 9002/9003 + 10 N) are free on 127.0.0.1. Probed, not
    reserved: the SITL is started at once after."""
    for n in range(first, last + 1):
        tcp = [5760 + 10 * n + k for k in range(4)]
        udp = [5501 + 10 * n, 9002 + 10 * n, 9003 + 10 * n]
        if all(_port_free(p, socket.SOCK_STREAM) for p in tcp) and \
                all(_port_free(p, socket.SOCK_DGRAM) for p in udp):
            return n
    raise ArduPilotError(f"no free SITL instance in {first}..{last}")


# No terrain database (no ground station serves it here), MAVLink 2 on the serial ports.
EXTRA_PARAMS = {
    "TERRAIN_ENABLE": 0,
    "SERIAL1_PROTOCOL": 2,
    "SERIAL2_PROTOCOL": 2,
}
"""Written beside the stock files, with :func:`stream_params`."""


class SitlProcess:
    """``arduplane`` as a child of this process, in ``workdir``; :meth:`stop` by PID.

    ``serials`` maps SERIAL port numbers to device strings (``udpclient:127.0.0.1:PORT``).
    SERIAL0 should be one of them: left as TCP it would wait for a client before starting.
    """

    def __init__(self, binary: Path, airframe: Airframe, home_lla_yaw: tuple, workdir: Path,
                 speedup: float, serials: dict[int, str], instance: int | None = None,
                 params: dict | None = None) -> None:
        self.binary = check_binary(Path(binary))
        self.airframe = airframe
        self.workdir = Path(workdir)
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.instance = free_instance() if instance is None else instance
        extra = self.workdir / "stealth-onboard.parm"
        every = {**EXTRA_PARAMS, **stream_params(), **dict(airframe.params), **(params or {})}
        extra.write_text("".join(f"{k} {v}\n" for k, v in every.items()))
        defaults = [str(self.binary.parent / f) for f in airframe.parm_files] + [str(extra)]
        lat, lon, alt, yaw = home_lla_yaw
        self.argv = [str(self.binary), "--model", airframe.model, "--speedup", f"{speedup:g}",
                     "--home", f"{lat:.7f},{lon:.7f},{alt:.2f},{yaw:.1f}", "--wipe",
                     "--defaults", ",".join(defaults), "--instance", str(self.instance)]
        for k, dev in sorted(serials.items()):
            self.argv += [f"--serial{k}", dev]
        self.proc: subprocess.Popen | None = None
        self._log = None

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc else None

    def start(self) -> SitlProcess:
        self._log = open(self.workdir / "arduplane.log", "w")  # noqa: SIM115 - closed in stop
        # its own session, so that a terminal's ^C reaches the replay (which stops it) only
        self.proc = subprocess.Popen(self.argv, cwd=self.workdir, stdout=self._log,
                                     stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     start_new_session=True)
        log.info("arduplane pid %d: %s", self.proc.pid, " ".join(self.argv))
        return self

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def stop(self, timeout_s: float = 5.0) -> int | None:
        """SIGTERM to our PID, then SIGKILL after ``timeout_s``; the exit code."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        if self._log is not None:
            self._log.close()
            self._log = None
        return self.proc.returncode

    def __enter__(self) -> SitlProcess:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


class GroundLink:
    """The replay's link to the autopilot (sysid 1, compid 1): what a ground station does,
    with every wait on the autopilot's clock (the last ``time_boot_ms`` seen)."""

    def __init__(self, conn, sysid: int = 1, compid: int = 1,
                 on_message: Callable[[Message], None] | None = None) -> None:
        self.conn = conn
        self.sysid, self.compid = sysid, compid
        self.boot_s = 0.0  # the autopilot's clock, from its time-stamped messages
        self.position: GlobalPositionInt | None = None
        self.mission_seq: int | None = None
        self.custom_mode: int | None = None
        self.armed = False
        self.gps_fix = 0
        self.home_seen = False
        self.on_message = on_message
        self.texts: list[tuple[float, str]] = []

    def _take(self, m: Message) -> None:
        if m.src_system != self.sysid or m.src_component != self.compid:
            return
        t = getattr(m, "time_boot_ms", None)
        if t is not None and t / 1000.0 > self.boot_s:
            self.boot_s = t / 1000.0
        if isinstance(m, GlobalPositionInt):
            self.position = m
        elif isinstance(m, Heartbeat):
            self.custom_mode = int(m.custom_mode)
            self.armed = bool(int(m.base_mode) & 128)
        elif isinstance(m, MissionCurrent):
            self.mission_seq = int(m.seq)
        elif isinstance(m, RawMessage):
            if m.type == "GPS_RAW_INT":
                self.gps_fix = int(m.fields.get("fix_type", 0))
            elif m.type == "SYSTEM_TIME":
                b = float(m.fields.get("time_boot_ms", 0)) / 1000.0
                self.boot_s = max(self.boot_s, b)
        elif isinstance(m, HomePosition):
            self.home_seen = True
        elif isinstance(m, StatusText):
            self.texts.append((self.boot_s, m.text))
            log.info("ardupilot: %s", m.text)
        if self.on_message is not None:
            self.on_message(m)

    def pump(self, timeout_s: float = 0.2) -> None:
        """Take what arrives within ``timeout_s`` (then everything queued)."""
        for m in self.conn.recv_all(timeout_s):
            self._take(m)

    def wait(self, cond: Callable[[], bool], autopilot_s: float, what: str,
             wall_s: float | None = None) -> None:
        """Pump until ``cond()``; :class:`ArduPilotError` after ``autopilot_s`` of the
        autopilot's clock (or ``wall_s`` of wall time with no clock running at all)."""
        start = self.boot_s
        wall_end = time.monotonic() + (wall_s if wall_s is not None else 30.0 + autopilot_s)
        while not cond():
            if self.boot_s - start > autopilot_s or time.monotonic() > wall_end:
                raise ArduPilotError(f"ArduPlane: {what} not seen within {autopilot_s:g} s "
                                     f"of autopilot time (at t_boot {self.boot_s:.1f} s)")
            self.pump(0.1)

    def recv_until(self, pred: Callable[[Message], bool], autopilot_s: float,
                   what: str, min_wall_s: float = 1.0) -> Message:
        """The first message of the autopilot for which ``pred`` holds, within
        ``autopilot_s`` of its clock but never less than ``min_wall_s`` of wall time (at x10
        two autopilot seconds are 0.2 s of wall time, which a busy machine can miss)."""
        got: list[Message] = []
        wall0 = time.monotonic()
        start, wall_end = self.boot_s, wall0 + 30.0 + autopilot_s
        while not got:
            late = self.boot_s - start > autopilot_s and time.monotonic() - wall0 > min_wall_s
            if late or time.monotonic() > wall_end:
                raise ArduPilotError(f"ArduPlane: no {what} within {autopilot_s:g} s of "
                                     f"autopilot time")
            try:
                m = self.conn.recv(0.1)
            except LinkTimeout:
                continue
            self._take(m)
            if m.src_system == self.sysid and m.src_component == self.compid and pred(m):
                got.append(m)
        return got[0]

    # -- parameters and commands ----------------------------------------------------------

    def get_param(self, name: str, autopilot_s: float = 10.0) -> float:
        for _ in range(5):
            self.conn.send(ParamRequestRead(target_system=self.sysid,
                                            target_component=self.compid, param_id=name))
            try:
                m = self.recv_until(lambda m: isinstance(m, ParamValue) and m.param_id == name,
                                    autopilot_s / 5, f"PARAM_VALUE {name}")
                return float(m.param_value)
            except ArduPilotError:
                continue
        raise ArduPilotError(f"ArduPlane: parameter {name} not readable")

    def set_param(self, name: str, value: float, autopilot_s: float = 10.0) -> float:
        for _ in range(5):
            self.conn.send(ParamSet(target_system=self.sysid, target_component=self.compid,
                                    param_id=name, param_value=float(value)))
            try:
                m = self.recv_until(lambda m: isinstance(m, ParamValue) and m.param_id == name,
                                    autopilot_s / 5, f"PARAM_VALUE {name}")
            except ArduPilotError:
                continue
            if abs(float(m.param_value) - value) < 1e-3 * max(1.0, abs(value)):
                return float(m.param_value)
        raise ArduPilotError(f"ArduPlane: parameter {name} not set to {value:g}")

    def command(self, command: int, *params: float, autopilot_s: float = 5.0) -> int:
        """COMMAND_LONG; the COMMAND_ACK result (retried while no answer)."""
        p = list(params) + [0.0] * (7 - len(params))
        for attempt in range(5):
            self.conn.send(CommandLong(target_system=self.sysid, target_component=self.compid,
                                       command=int(command), confirmation=attempt,
                                       **{f"param{i + 1}": float(v) for i, v in enumerate(p)}))
            try:
                m = self.recv_until(lambda m: isinstance(m, CommandAck)
                                    and int(m.command) == int(command), autopilot_s,
                                    f"COMMAND_ACK {int(command)}")
                return int(m.result)
            except ArduPilotError:
                continue
        raise ArduPilotError(f"ArduPlane: no COMMAND_ACK for command {int(command)}")

    def stream(self, message_id: int, hz: float) -> None:
        self.conn.send(set_message_interval(target_system=self.sysid,
                                            target_component=self.compid,
                                            message_id=message_id, interval_s=1.0 / hz))

    def mission_client(self):
        from stealth_onboard.link.mission_client import MissionClient, MissionTimeouts

        # ArduPilot re-asks every 1 s and gives up 8 s after the last item, autopilot time:
        # at x20 that is 50 ms / 0.4 s of wall time, so answer fast and retry its requests
        return MissionClient(self.conn, target_system=self.sysid,
                             target_component=self.compid,
                             timeouts=MissionTimeouts(response_s=1.0, item_s=1.0,
                                                      max_retries=5, operation_s=20.0))


def home_of(sc: Scenario) -> tuple[float, float, float, float]:
    """Home: the ground below the scenario's start, at the origin's altitude (so ArduPlane's
    relative altitude is the scenario's z), yaw along the start course (compass degrees)."""
    lat, lon, _ = enu_km_to_geodetic(sc.start_km[0], sc.start_km[1], 0.0, sc.origin)
    yaw = (90.0 - math.degrees(sc.start_course_rad)) % 360.0
    return lat, lon, sc.origin.alt_m, yaw


def _item(sc: Scenario, seq: int, command: int, xyz_km, frame=MavFrame.GLOBAL_RELATIVE_ALT_INT,
          **params) -> MissionItemInt:
    lat, lon, alt = enu_km_to_geodetic(*xyz_km, sc.origin)
    return MissionItemInt(seq=seq, frame=frame, command=command,
                          lat_deg=round(lat * 1e7) / 1e7, lon_deg=round(lon * 1e7) / 1e7,
                          alt_m=round(alt - sc.origin.alt_m, 2), **params)


def home_item(sc: Scenario) -> MissionItemInt:
    lat, lon, alt, _ = home_of(sc)
    return MissionItemInt(seq=0, frame=MavFrame.GLOBAL_INT, command=MavCmd.NAV_WAYPOINT,
                          lat_deg=round(lat * 1e7) / 1e7, lon_deg=round(lon * 1e7) / 1e7,
                          alt_m=round(alt, 2))


def course_unit(sc: Scenario) -> np.ndarray:
    return np.array([math.cos(sc.start_course_rad), math.sin(sc.start_course_rad), 0.0])


def approach_point_km(sc: Scenario, airframe: Airframe) -> np.ndarray:
    """Where the climb loiter is: ``approach_km`` behind the start on its course, at the
    start's altitude, moved inside the region if the start is near its edge."""
    p = np.asarray(sc.start_km, dtype=float) - airframe.approach_km * course_unit(sc)
    lo = sc.region.lo + airframe.loiter_radius_m / 1000.0
    hi = sc.region.hi - airframe.loiter_radius_m / 1000.0
    p[:2] = np.clip(p[:2], lo[:2], hi[:2])
    p[2] = sc.start_km[2]
    return p


def takeoff_items(sc: Scenario, airframe: Airframe) -> list[MissionItemInt]:
    """Home; NAV_TAKEOFF (15 deg pitch) along the start course; NAV_LOITER_TO_ALT at the
    approach point up to the start's altitude, left when heading for the next item; the start;
    a waypoint 10 km on along the start course (kept on course if the hand-over is late)."""
    u = course_unit(sc)
    start = np.asarray(sc.start_km, dtype=float)
    ap = approach_point_km(sc, airframe)
    out_pt = start + 10.0 * u
    out_pt[:2] = np.clip(out_pt[:2], sc.region.lo[:2], sc.region.hi[:2])
    ground = np.array([start[0], start[1], airframe.takeoff_alt_m / 1000.0])
    return [
        home_item(sc),
        _item(sc, 1, MavCmd.NAV_TAKEOFF, ground, param1=15.0),
        _item(sc, 2, MAV_CMD_NAV_LOITER_TO_ALT, ap, param1=1.0),  # heading required
        _item(sc, 3, MavCmd.NAV_WAYPOINT, start),
        _item(sc, 4, MavCmd.NAV_WAYPOINT, out_pt),
    ]


START_ITEM = 3
"""The start's seq in :func:`takeoff_items`."""


def local_km(sc: Scenario, m: GlobalPositionInt) -> np.ndarray:
    return np.asarray(geodetic_to_enu_km(m.lat_deg, m.lon_deg, m.alt_m, sc.origin))


def get_airborne(link: GroundLink, sc: Scenario, airframe: Airframe,
                 say: Callable[[str], None] = lambda _m: None) -> None:
    """Ready, takeoff mission, armed, AUTO; returns once the plane has left the climb loiter
    at the start's altitude and flies to the start (MISSION_CURRENT = :data:`START_ITEM`)."""
    for msg_id in (33, 30, 24, 2):  # GLOBAL_POSITION_INT, ATTITUDE, GPS_RAW_INT, SYSTEM_TIME
        link.stream(msg_id, 10.0)
    link.wait(lambda: link.gps_fix >= 3 and link.position is not None, 120.0, "a 3D GPS fix")
    items = takeoff_items(sc, airframe)
    link.mission_client().upload(items)
    say(f"ardupilot: takeoff mission of {len(items)} items accepted at t_boot "
        f"{link.boot_s:.0f} s")
    # pre-arm checks settle (EKF, home) over tens of autopilot seconds: retry the arming
    deadline = link.boot_s + 180.0
    while True:
        r = link.command(MavCmd.COMPONENT_ARM_DISARM, 1.0)
        if r == MavResult.ACCEPTED:
            break
        if link.boot_s > deadline:
            raise ArduPilotError(f"ArduPlane refused to arm (COMMAND_ACK {r}); last texts: "
                                 f"{[t for _, t in link.texts[-5:]]}")
        link.wait(lambda s=link.boot_s: link.boot_s > s + 2.0, 10.0, "the clock")
    if link.command(MavCmd.DO_SET_MODE, 1.0, PLANE_MODE_AUTO) != MavResult.ACCEPTED:
        raise ArduPilotError("ArduPlane refused AUTO")
    say(f"ardupilot: armed, AUTO at t_boot {link.boot_s:.0f} s; climbing to "
        f"{sc.start_km[2] * 1000:.0f} m")
    climb_s = 120.0 + 4.0 * sc.start_km[2] * 1000.0 / 3.0  # at 3 m/s at least, generously
    link.wait(lambda: link.mission_seq is not None and link.mission_seq >= START_ITEM,
              climb_s, "the climb to the start altitude")
    say(f"ardupilot: at {link.position.relative_alt_m:.0f} m, heading for the start at "
        f"t_boot {link.boot_s:.0f} s")


# Stream groups (Hz, autopilot time) per SERIAL port: SERIAL0 is the replay's monitor and
# ground station, SERIAL1 the companion computer, SERIAL2 the threat emitter's view of the
# vehicle. Only what each link uses: at x20 every stock stream at its stock rate is a few
# thousand messages per wall second, more than a busy Python reader keeps up with.
_GROUPS = ("RAW_SENS", "EXT_STAT", "RC_CHAN", "RAW_CTRL", "POSITION", "EXTRA1", "EXTRA2",
           "EXTRA3", "ADSB")
STREAMS = {
    0: {"EXT_STAT": 2, "POSITION": 10, "EXTRA1": 10},  # MISSION_CURRENT, positions, ATTITUDE
    1: {"EXT_STAT": 2},  # MISSION_CURRENT; the daemon asks for its positions and attitude
    2: {"POSITION": 5},  # GLOBAL_POSITION_INT for the emitter's range triggers and clock
}


def stream_params() -> dict[str, int]:
    return {f"SR{port}_{g}": rates.get(g, 0) for port, rates in STREAMS.items()
            for g in _GROUPS}


@dataclass(frozen=True)
class Interpretation:
    """How a scenario is flown by an airframe slower than the scenario's vehicle.

    The geometry (region, start, goal, radars, range triggers) is kept in km. The plane flies
    at its own cruise speed; every time trigger is scaled by ``time_scale`` = v_scenario /
    v_airframe, so each pop-up appears where the scenario's vehicle would have been along the
    same route. The planner plans with the airframe's speed and a bank limit ``roll_margin_deg``
    below the scenario's (ROLL_LIMIT_DEG is set to it): ArduPlane overshoots its limit, and
    the flight is judged against the scenario's own limit.
    """

    airframe: Airframe
    scenario_speed_m_s: float
    time_scale: float
    scenario_roll_limit_deg: float
    roll_margin_deg: float
    pitch_limit_deg: float
    speedup: float

    @property
    def roll_limit_deg(self) -> float:
        return self.scenario_roll_limit_deg - self.roll_margin_deg

    def describe(self) -> dict:
        return {**self.airframe.describe(), "roll_limit_deg": self.roll_limit_deg,
                "roll_margin_deg": self.roll_margin_deg,
                "judged_roll_limit_deg": self.scenario_roll_limit_deg,
                "planned_pitch_limit_deg": self.pitch_limit_deg,
                "scenario_speed_m_s": self.scenario_speed_m_s, "time_scale": self.time_scale,
                "speedup": self.speedup,
                "interpretation": (
                    f"geometry and radars as in the scenario (km); flown at the airframe's "
                    f"cruise {self.airframe.cruise_m_s:g} m/s instead of "
                    f"{self.scenario_speed_m_s:.1f} m/s; time triggers x{self.time_scale:.3f} "
                    f"(each pop-up where the scenario's vehicle would meet it along the "
                    f"route); planned and flown at ROLL_LIMIT_DEG {self.roll_limit_deg:g}, "
                    f"judged at {self.scenario_roll_limit_deg:g} deg")}


DEFAULT_ROLL_MARGIN_DEG = 5.0
"""Bank limit set on ArduPlane below the scenario's: the overshoot measured over flights with
several turns (docs/operations.md, "ArduPilot Plane")."""


def interpret(scenario_path: str | Path, sc: Scenario, airframe: Airframe, speedup: float,
              out_path: Path, roll_margin_deg: float = DEFAULT_ROLL_MARGIN_DEG):
    """Write the scenario as flown by ``airframe`` to ``out_path`` (speed and time triggers,
    see :class:`Interpretation`) and load it: ``(flown scenario, interpretation)``."""
    import yaml

    from stealth_onboard.scenario import load_scenario

    v_sc = sc.limits.speed_m_s
    k = v_sc / airframe.cruise_m_s
    raw = yaml.safe_load(Path(scenario_path).read_text())
    raw["vehicle"]["speed_km_h"] = round(airframe.cruise_m_s * 3.6, 6)
    for th in raw.get("threats", []):
        trig = th.get("trigger") or {}
        if trig.get("at_time_s") is not None:
            trig["at_time_s"] = float(trig["at_time_s"]) * k
    raw.pop("templates", None)
    raw["description"] = (f"{raw.get('description', '')} -- as flown by ArduPlane "
                          f"{airframe.model} at {airframe.cruise_m_s:g} m/s, time triggers "
                          f"x{k:.4f}").strip()
    out_path.write_text(yaml.safe_dump(raw, sort_keys=False))
    flown = load_scenario(out_path)
    return flown, Interpretation(airframe, v_sc, k, sc.limits.max_roll_deg, roll_margin_deg,
                                 min(sc.limits.max_pitch_deg, airframe.pitch_limit_deg),
                                 speedup)


def straight_items(sc: Scenario, n_waypoints: int = 4) -> list[MissionItemInt]:
    """The operator's mission as the built-in replay's vehicle holds it: home, then
    ``n_waypoints`` evenly spaced from the start to the goal (goal last)."""
    s, g = np.asarray(sc.start_km, dtype=float), np.asarray(sc.goal_km, dtype=float)
    pts = [s + (g - s) * (i / n_waypoints) for i in range(1, n_waypoints + 1)]
    return [home_item(sc)] + [_item(sc, i + 1, MavCmd.NAV_WAYPOINT, p)
                              for i, p in enumerate(pts)]


def daemon_threats_heard(log_path: Path) -> int:
    """Radars the daemon has logged as added (``event=threat change=added``) so far."""
    try:
        text = Path(log_path).read_text(errors="replace")
    except OSError:
        return 0
    return text.count("event=threat change=added")


class PopupPacer:
    """Real time for the daemon's answer to each pop-up, as for the hand-over.

    The daemon plans on wall time: at ``--speedup`` N each wall second it takes to answer a
    new radar is N seconds of flight (a cycle over its budget on a loaded machine, x5: 200 m
    of the jet's). :meth:`update` sets SIM_SPEEDUP 1 from ``lead_s`` of scenario time before
    each time trigger (or as soon as the daemon logs a radar it has not answered: range
    triggers) until ``answered(n)`` holds for the radars heard by then (the replay's test:
    an accepted upload, or the flown mission judged safe, after the n-th radar), or after
    ``max_wall_s``; then N again. While the daemon thinks, the plane flies what it would on a
    real aircraft. ``windows``: (scenario t from, to, wall s) of each real-time stretch.
    ``LEAD_S``: the SITL needs a few passes of the monitor loop to slow down.
    """

    LEAD_S = 3.0
    MAX_WALL_S = 60.0

    def __init__(self, link: GroundLink, speedup: float, time_triggers_s, log_path: Path,
                 answered: Callable[[int], bool], n_known: int, lead_s: float = LEAD_S,
                 max_wall_s: float = MAX_WALL_S, say: Callable[[str], None] = lambda _m: None):
        self.link, self.speedup, self.log_path = link, float(speedup), Path(log_path)
        self.pending = sorted(float(t) for t in time_triggers_s)
        self.answered, self.done = answered, int(n_known)
        self.lead_s, self.max_wall_s, self.say = float(lead_s), float(max_wall_s), say
        self.windows: list[tuple[float, float, float]] = []
        self._slow: tuple[float, float, int] | None = None  # (t from, wall from, radars)

    @property
    def slow_wall_s(self) -> float:
        """Wall seconds spent at real time so far (the open stretch included)."""
        open_s = time.monotonic() - self._slow[1] if self._slow else 0.0  # wall: a real-time span
        return sum(w for _, _, w in self.windows) + open_s

    def update(self, t_s: float) -> None:
        """Call with the scenario time of the latest fix, every pass of the monitor loop."""
        if self._slow is None:
            due = [x for x in self.pending if x - self.lead_s <= t_s]
            heard = daemon_threats_heard(self.log_path)
            if not due and heard <= self.done:
                return
            self.pending = [x for x in self.pending if x - self.lead_s > t_s]
            self.link.set_param("SIM_SPEEDUP", 1.0)
            wall_from = time.monotonic()  # wall: a window at SIM_SPEEDUP 1 is real time
            self._slow = (t_s, wall_from, max(self.done + len(due), heard))
            self.say(f"ardupilot: real time at t = {t_s:.1f} s for the daemon's answer to "
                     f"radar {self._slow[2]}")
            return
        t_from, wall_from, n = self._slow
        wall = time.monotonic() - wall_from  # wall: bounded by max_wall_s in real time
        n = max(n, daemon_threats_heard(self.log_path))
        self._slow = (t_from, wall_from, n)
        if not self.answered(n) and wall < self.max_wall_s:
            return
        self.link.set_param("SIM_SPEEDUP", self.speedup)
        self.windows.append((t_from, t_s, round(wall, 2)))
        self.done, self._slow = n, None
        self.say(f"ardupilot: daemon answered radar {n} at t = {t_s:.1f} s "
                 f"({wall:.1f} s of wall time); x{self.speedup:g} again")
