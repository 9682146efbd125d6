"""The MAVLink-speaking SITL vehicle: a fixed-wing autopilot imitation around the pure model.

Two layers:

- :class:`SimAutopilot` is the vehicle's logic with no sockets and no sleeping: feed it
  received messages (:meth:`SimAutopilot.handle`), advance it in sim time
  (:meth:`SimAutopilot.advance_to`) and tick the mission protocol timers
  (:meth:`SimAutopilot.tick`); each returns ``(link, message)`` pairs to send (``link`` None:
  every link). Unit tests drive it with a :class:`~sim.clock.ManualClock`.
- :func:`run_vehicle` opens the links (:class:`stealth_onboard.link.connection.Connection`, one per
  ``--connect`` URL), and loops: poll, handle, advance to the sim clock, send, sleep a little.

The mission protocol is :class:`stealth_onboard.link.mission_server.MissionServer` (flavour
ardupilot or px4). Its timers run on the **wall** clock (``time.monotonic``), not on sim time:
the peer uploading a mission is a real-time program, and at x50 a 1 s re-request timer in sim
time would fire every 20 ms of wall time and cancel an upload after 160 ms. Everything else
(dynamics, telemetry rates, STATUSTEXT time stamps, ``time_boot_ms``) is sim time.

Frames and units: the vehicle flies in the scenario's local ENU frame (km); positions go to and
from WGS84 through :mod:`stealth_onboard.geo`. Home is the scenario origin (its ``alt_m`` AMSL):
``relative_alt`` and the GLOBAL_RELATIVE_ALT frames are relative to it. Terrain frames are
treated as relative (the sim has no terrain).
"""

from __future__ import annotations

import json
import logging
import math
import signal
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

from sim.clock import Clock, ManualClock, SimClock
from sim.guidance import Guidance, Mode, NavItem
from sim.vehicle import AirframeLimits, AirState, FixedWing
from stealth_onboard.clock import MONOTONIC
from stealth_onboard.geo import enu_km_to_geodetic, geodetic_to_enu_km
from stealth_onboard.link.messages import (
    Attitude,
    CommandAck,
    CommandLong,
    GlobalPositionInt,
    Heartbeat,
    HomePosition,
    MavAutopilot,
    MavCmd,
    MavComponent,
    MavFrame,
    MavMissionType,
    MavModeFlag,
    MavParamType,
    MavResult,
    MavSeverity,
    MavState,
    MavType,
    Message,
    MissionCount,
    MissionCurrent,
    MissionItemInt,
    MissionItemReached,
    MissionSetCurrent,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValue,
    RawMessage,
    StatusText,
    SysStatus,
    VfrHud,
)
from stealth_onboard.link.mission_server import MissionServer, ServerFlavour
from stealth_onboard.scenario import Scenario

log = logging.getLogger(__name__)

# Message ids (common.xml) for SET_MESSAGE_INTERVAL / REQUEST_MESSAGE.
MSG_ID = {"SYS_STATUS": 1, "ATTITUDE": 30, "GLOBAL_POSITION_INT": 33, "MISSION_CURRENT": 42,
          "VFR_HUD": 74, "HOME_POSITION": 242, "HEARTBEAT": 0}
MAV_CMD_GET_HOME_POSITION = 410

#: Default telemetry periods, sim seconds.
DEFAULT_PERIODS_S = {"HEARTBEAT": 1.0, "SYS_STATUS": 1.0, "GLOBAL_POSITION_INT": 0.1,
                     "ATTITUDE": 0.1, "VFR_HUD": 0.25, "MISSION_CURRENT": 1.0}

NAV_COMMANDS = {MavCmd.NAV_WAYPOINT: "waypoint", MavCmd.NAV_LOITER_UNLIM: "loiter",
                MavCmd.NAV_LOITER_TURNS: "loiter", MavCmd.NAV_LOITER_TIME: "loiter",
                MavCmd.NAV_RETURN_TO_LAUNCH: "rtl"}
_AMSL_FRAMES = {MavFrame.GLOBAL, MavFrame.GLOBAL_INT}
_RELATIVE_FRAMES = {MavFrame.GLOBAL_RELATIVE_ALT, MavFrame.GLOBAL_RELATIVE_ALT_INT,
                    MavFrame.GLOBAL_TERRAIN_ALT, MavFrame.GLOBAL_TERRAIN_ALT_INT}

# -- flight modes per flavour --------------------------------------------------------------

#: ArduPilot Plane custom_mode numbers.
ARDUPILOT_MODES = {Mode.AUTO: 10, Mode.RTL: 11, Mode.LOITER: 12}
PX4_MAIN_AUTO = 4
#: PX4 AUTO sub modes.
PX4_SUB_MODES = {Mode.LOITER: 3, Mode.AUTO: 4, Mode.RTL: 5}


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4 packs its mode in custom_mode: main mode in bits 16-23, sub mode in 24-31."""
    return (main << 16) | (sub << 24)


def custom_mode_for(mode: Mode, flavour: ServerFlavour) -> int:
    if flavour == ServerFlavour.ARDUPILOT:
        return ARDUPILOT_MODES[mode]
    return px4_custom_mode(PX4_MAIN_AUTO, PX4_SUB_MODES[mode])


def mode_from_custom(custom_mode: int, flavour: ServerFlavour,
                     sub_mode: int | None = None) -> Mode | None:
    """The mode a DO_SET_MODE / SET_MODE asks for, or None if the sim does not fly it.

    PX4 DO_SET_MODE gives main and sub mode as param2 / param3 (``sub_mode``); SET_MODE packs
    them in custom_mode.
    """
    if flavour == ServerFlavour.ARDUPILOT:
        for m, n in ARDUPILOT_MODES.items():
            if n == custom_mode:
                return m
        return None
    if sub_mode is None:
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    else:
        main, sub = custom_mode, sub_mode
    if main != PX4_MAIN_AUTO:
        return None
    for m, n in PX4_SUB_MODES.items():
        if n == sub:
            return m
    return None


BASE_MODE = (MavModeFlag.CUSTOM_MODE_ENABLED | MavModeFlag.SAFETY_ARMED
             | MavModeFlag.STABILIZE_ENABLED | MavModeFlag.GUIDED_ENABLED
             | MavModeFlag.AUTO_ENABLED)

# -- parameters ----------------------------------------------------------------------------


@dataclass(frozen=True)
class ParamSpec:
    """One vehicle parameter: which :class:`AirframeLimits` field it is, scale and range."""

    name: str
    field: str
    scale: float = 1.0  # parameter value = field value * scale
    lo: float = -math.inf
    hi: float = math.inf
    sign: float = 1.0  # -1: the parameter is the negative of the field (a minimum pitch)


#: The parameters each flavour exposes (its own names).
PARAMS = {
    ServerFlavour.ARDUPILOT: (
        ParamSpec("ROLL_LIMIT_DEG", "max_roll_deg", lo=5.0, hi=85.0),
        ParamSpec("PTCH_LIM_MAX_DEG", "max_pitch_deg", lo=5.0, hi=85.0),
        ParamSpec("PTCH_LIM_MIN_DEG", "max_pitch_deg", lo=-85.0, hi=-5.0, sign=-1.0),
        ParamSpec("AIRSPEED_CRUISE", "speed_m_s", lo=5.0, hi=1000.0),
    ),
    ServerFlavour.PX4: (
        ParamSpec("FW_R_LIM", "max_roll_deg", lo=5.0, hi=85.0),
        ParamSpec("FW_P_LIM_MAX", "max_pitch_deg", lo=5.0, hi=85.0),
        ParamSpec("FW_P_LIM_MIN", "max_pitch_deg", lo=-85.0, hi=-5.0, sign=-1.0),
        ParamSpec("FW_AIRSPD_TRIM", "speed_m_s", lo=5.0, hi=1000.0),
    ),
}
#: ArduPilot Plane before 4.5 (centidegrees, cm/s): give ``params=`` to fly as that firmware.
PARAMS_PLANE_4_4 = (
    ParamSpec("LIM_ROLL_CD", "max_roll_deg", scale=100.0, lo=500.0, hi=8500.0),
    ParamSpec("LIM_PITCH_MAX", "max_pitch_deg", scale=100.0, lo=500.0, hi=8500.0),
    ParamSpec("LIM_PITCH_MIN", "max_pitch_deg", scale=100.0, lo=-8500.0, hi=-500.0, sign=-1.0),
    ParamSpec("TRIM_ARSPD_CM", "speed_m_s", scale=100.0, lo=500.0, hi=100000.0),
)

# -- missions from a scenario --------------------------------------------------------------


def home_item(scenario: Scenario) -> MissionItemInt:
    """The home item (ArduPilot seq 0): the scenario origin, AMSL."""
    o = scenario.origin
    return MissionItemInt(seq=0, frame=MavFrame.GLOBAL_INT, command=MavCmd.NAV_WAYPOINT,
                          lat_deg=o.lat_deg, lon_deg=o.lon_deg, alt_m=o.alt_m)


def waypoint_items(scenario: Scenario, points_km: Sequence[Sequence[float]],
                   flavour: ServerFlavour | str) -> list[MissionItemInt]:
    """MAV_CMD_NAV_WAYPOINT items (GLOBAL_RELATIVE_ALT_INT, altitude above home) through
    ``points_km`` (local ENU km); with the home item first for the ArduPilot flavour."""
    flavour = ServerFlavour(flavour)
    out = [home_item(scenario)] if flavour == ServerFlavour.ARDUPILOT else []
    for x, y, z in points_km:
        lat, lon, alt = enu_km_to_geodetic(x, y, z, scenario.origin)
        out.append(MissionItemInt(seq=len(out), frame=MavFrame.GLOBAL_RELATIVE_ALT_INT,
                                  command=MavCmd.NAV_WAYPOINT, lat_deg=round(lat * 1e7) / 1e7,
                                  lon_deg=round(lon * 1e7) / 1e7,
                                  alt_m=round(alt - scenario.origin.alt_m, 3)))
    return out


def straight_mission(scenario: Scenario, flavour: ServerFlavour | str,
                     n_waypoints: int = 4) -> list[MissionItemInt]:
    """The operator's mission: ``n_waypoints`` evenly spaced on the straight line from the
    scenario start to its goal (the goal last), altitude interpolated."""
    if n_waypoints < 1:
        raise ValueError("n_waypoints must be >= 1")
    s, g = scenario.start_km, scenario.goal_km
    pts = [tuple(s[k] + (g[k] - s[k]) * (i / n_waypoints) for k in range(3))
           for i in range(1, n_waypoints + 1)]
    return waypoint_items(scenario, pts, flavour)


def read_wpl_items(path: str | Path) -> list[MissionItemInt]:
    """A ``QGC WPL 110`` file -> mission items (validated by the project's reader: errors name
    the file, line and field)."""
    from stealth_onboard.mission.items import to_mission_item_int
    from stealth_onboard.mission.qgc_wpl import read_wpl

    return [replace(to_mission_item_int(item), seq=i) for i, item in enumerate(read_wpl(path))]


# -- the vehicle ---------------------------------------------------------------------------

Out = list[tuple[int | None, Message]]


@dataclass
class FlightRecord:
    """What the vehicle did, for tests and the later replay (sim time, local km, rad)."""

    t_s: list[float] = field(default_factory=list)
    xyz_km: list[tuple[float, float, float]] = field(default_factory=list)
    roll_rad: list[float] = field(default_factory=list)
    pitch_rad: list[float] = field(default_factory=list)
    reached: list[tuple[float, int]] = field(default_factory=list)


class SimAutopilot:
    """The vehicle: model + guidance + mission server + telemetry, driven from outside."""

    def __init__(self, scenario: Scenario, *, flavour: ServerFlavour | str = "ardupilot",
                 system_id: int = 1, component_id: int = MavComponent.AUTOPILOT1,
                 clock: Clock, step_s: float = 0.02, wall_clock: Callable[[], float] =
                 MONOTONIC.now, airframe: AirframeLimits | None = None,
                 record: bool = False, params: Sequence[ParamSpec] | None = None) -> None:
        self.scenario = scenario
        self.flavour = ServerFlavour(flavour)
        self.system_id = system_id
        self.component_id = component_id
        self.clock = clock
        self.step_s = step_s
        self._wall = wall_clock
        self.limits = airframe or AirframeLimits.from_vehicle_limits(scenario.limits)
        sx, sy, sz = scenario.start_km
        self.t_s = max(0.0, clock.now())
        self.model = FixedWing(AirState(sx, sy, sz, scenario.start_course_rad), self.limits)
        self.guidance = Guidance(self.limits, home_km=(0.0, 0.0, 0.0))
        self.record = FlightRecord() if record else None
        self._periods = dict(DEFAULT_PERIODS_S)
        self._next_due = {name: self.t_s for name in self._periods}
        # the parameters it answers (default: its flavour's); () answers none
        self._params = tuple(PARAMS[self.flavour] if params is None else params)
        self._internal_current = False
        self._has_route = False  # an AUTO route is being flown (not finished)
        self._pending: Out = []
        self._peer_link: dict[tuple[int, int], int] = {}
        self.server = MissionServer(system_id=system_id, component_id=component_id,
                                    flavour=self.flavour, home=home_item(scenario),
                                    on_mission=self._on_mission, on_current=self._on_current)
        self._last_current_sent: int | None = None
        #: called with (sim time, items) whenever a whole MISSION upload is accepted
        self.on_accepted: Callable[[float, tuple], None] | None = None
        self.statustext(f"SIM {self.flavour.value} fixed-wing ready, x{clock.speedup:g}")

    # -- public API ----------------------------------------------------------------------

    @property
    def state(self) -> AirState:
        return self.model.state

    @property
    def mode(self) -> Mode:
        return self.guidance.mode

    def statustext(self, text: str, severity: int = MavSeverity.INFO) -> None:
        log.info("%s", text)
        self._pending.append((None, StatusText(severity=severity, text=text[:50])))

    def preload(self, items: Sequence[MissionItemInt]) -> None:
        """Store a mission as if it had been uploaded (through the MissionServer protocol,
        from a local pseudo-peer whose replies are discarded), and start flying it."""
        peer = dict(src_system=self.system_id, src_component=250)
        now = self._wall()
        self.server.handle(MissionCount(target_system=self.system_id,
                                        target_component=self.component_id,
                                        count=len(items), **peer), now)
        for i, it in enumerate(items):
            self.server.handle(replace(it, seq=i, target_system=self.system_id,
                                       target_component=self.component_id,
                                       mission_type=MavMissionType.MISSION, **peer), now)
        if len(self.server.mission()) != len(items) and items:
            raise ValueError("pre-loaded mission was not accepted (see the log)")

    def handle(self, msg: Message, link: int = 0) -> Out:
        """Process one received message from ``link``; returns what to send."""
        if msg.src_system == self.system_id and msg.src_component == self.component_id:
            return []  # our own echo (a shared bus)
        self._peer_link[(msg.src_system, msg.src_component)] = link
        out: Out = []
        reply = self._handle(msg)
        out.extend((link, m) for m in reply)
        return self._flush(out)

    def tick(self) -> Out:
        """Mission protocol timers (wall clock)."""
        return self._flush([(self._link_for(m), m) for m in self.server.tick(self._wall())])

    def advance_to(self, t_s: float) -> Out:
        """Fly until sim time ``t_s`` in fixed steps; telemetry due on the way."""
        out: Out = []
        while self.t_s + self.step_s <= t_s + 1e-9:
            self._step()
            out.extend(self._telemetry(self.t_s))
        return self._flush(out)

    def step_once(self) -> Out:
        """One fixed step (for tests with a manual clock)."""
        self._step()
        return self._flush(self._telemetry(self.t_s))

    # -- internals -----------------------------------------------------------------------

    def _flush(self, out: Out) -> Out:
        if self._pending:
            out = self._pending + out
            self._pending = []
        return out

    def _link_for(self, m: Message) -> int | None:
        ts, tc = getattr(m, "target_system", 0), getattr(m, "target_component", 0)
        return self._peer_link.get((ts, tc))

    def _step(self) -> None:
        g = self.guidance.update(self.model.state)
        self.model.roll_cmd_rad = g.roll_cmd_rad
        self.model.pitch_cmd_rad = g.pitch_cmd_rad
        self.model.step(self.step_s)
        self.t_s += self.step_s
        for seq in g.reached:
            self._reached(seq)
        if self.record is not None:
            s = self.model.state
            self.record.t_s.append(self.t_s)
            self.record.xyz_km.append(s.xyz_km)
            self.record.roll_rad.append(s.roll_rad)
            self.record.pitch_rad.append(s.pitch_rad)

    def _reached(self, seq: int) -> None:
        self._pending.append((None, MissionItemReached(seq=seq)))
        if self.record is not None:
            self.record.reached.append((self.t_s, seq))
        self.statustext(f"Reached waypoint #{seq}")
        items = self.server.mission()
        nxt = self.guidance.current_seq
        if self.guidance.complete:
            self._has_route = False
            self.statustext("Mission complete, loitering")
            nxt = seq
        if nxt is not None and nxt < len(items):
            self._internal_current = True
            try:
                self.server.set_current(nxt)
            finally:
                self._internal_current = False
            self._send_mission_current()

    def _send_mission_current(self) -> None:
        self._pending.append((None, self._mission_current()))

    def _mission_current(self) -> MissionCurrent:
        mc = self.server.mission_current()
        n_nav = len(self._nav_items(self.server.mission()))
        state = 1 if n_nav == 0 else (5 if self.guidance.complete else 3)
        mode = 1 if self.mode is Mode.AUTO else 2
        self._last_current_sent = mc.seq
        return replace(mc, mission_state=state, mission_mode=mode)

    # -- missions ------------------------------------------------------------------------

    def _nav_items(self, items: Sequence[MissionItemInt]) -> list[NavItem]:
        out = []
        first = 1 if self.flavour == ServerFlavour.ARDUPILOT else 0
        for it in items[first:]:
            kind = NAV_COMMANDS.get(it.command)
            if kind is None:
                continue
            if kind == "rtl":
                out.append(NavItem(it.seq, 0.0, 0.0, self.state.z_km, "rtl"))
                continue
            if it.frame in _AMSL_FRAMES:
                alt = it.alt_m
            elif it.frame in _RELATIVE_FRAMES:
                alt = it.alt_m + self.scenario.origin.alt_m
            else:
                continue  # not a global position: not flown
            x, y, z = geodetic_to_enu_km(it.lat_deg, it.lon_deg, alt, self.scenario.origin)
            acc = it.param2 / 1000.0 if it.command == MavCmd.NAV_WAYPOINT else 0.0
            out.append(NavItem(it.seq, x, y, z, kind, max(acc, 0.0)))
        return out

    def _on_mission(self, mission_type, items) -> None:
        if mission_type != MavMissionType.MISSION:
            return
        if self.on_accepted is not None:
            self.on_accepted(self.clock.now(), tuple(items))
        nav = self._nav_items(items)
        self.statustext(f"Mission accepted: {len(items)} items, {len(nav)} nav")
        if not nav:
            self._has_route = False
            self.guidance.set_mission([], self.state)
            return
        g = self.guidance
        if self._has_route and self.flavour == ServerFlavour.ARDUPILOT and g.items \
                and not g.complete:
            # ArduPilot: the leg being flown is kept (old target) until set-current or until
            # it is reached; then the new mission goes on after that seq.
            old = g.items[g.index]
            g.keep_leg([old] + [n for n in nav if n.seq > old.seq], self.state)
            return
        if self._has_route:
            # PX4 flavour: the new mission at the same seq, from where the vehicle is.
            cur = self.server.current_seq
            idx = next((i for i, n in enumerate(nav) if n.seq >= cur), 0)
        else:
            idx = 0  # no route yet, or finished: start the new one at once
        self._start_route(nav, idx)

    def _start_route(self, nav: list[NavItem], idx: int) -> None:
        self.guidance.set_mission(nav, self.state, idx)
        self._has_route = not self.guidance.complete
        if self.mode is not Mode.AUTO:
            return
        seq = nav[idx].seq if idx < len(nav) else nav[-1].seq
        if seq != self.server.current_seq:
            self._internal_current = True
            try:
                self.server.set_current(seq)
            finally:
                self._internal_current = False
        self._send_mission_current()
        self.statustext(f"Mission: flying to #{seq}")

    def _on_current(self, seq: int) -> None:
        if self._internal_current:
            return
        self._fly_from_seq(seq)
        self._send_mission_current()  # on every link, not only the one that asked

    def _fly_from_seq(self, seq: int) -> None:
        """Set-current from a peer, honoured in flight: straight to the first nav item >= seq."""
        nav = self._nav_items(self.server.mission())
        idx = next((i for i, n in enumerate(nav) if n.seq >= seq), None)
        if idx is None:
            self.statustext(f"Set current {seq}: no navigation item", MavSeverity.WARNING)
            return
        self.guidance.set_mission(nav, self.state, idx)
        self._has_route = True
        if nav[idx].seq != seq:
            self._internal_current = True
            try:
                self.server.set_current(nav[idx].seq)
            finally:
                self._internal_current = False
        self.statustext(f"Flying to #{nav[idx].seq}")

    def set_mode(self, mode: Mode) -> None:
        if mode is self.mode and mode is not Mode.AUTO:
            return
        self.guidance.set_mode(mode, self.state)
        self.statustext(f"Mode {mode.value}")
        self._pending.append((None, self._heartbeat()))
        if mode is Mode.AUTO:
            self._send_mission_current()

    # -- message handlers ----------------------------------------------------------------

    def _handle(self, msg: Message) -> list[Message]:
        if isinstance(msg, CommandLong):
            if not self._for_me(msg):
                return []
            return self._on_command(msg)
        if isinstance(msg, ParamRequestList | ParamRequestRead | ParamSet):
            if not self._for_me(msg):
                return []
            return self._on_param(msg)
        if isinstance(msg, RawMessage) and msg.type == "SET_MODE":
            if msg.fields.get("target_system") not in (0, self.system_id):
                return []
            mode = mode_from_custom(int(msg.fields.get("custom_mode", -1)), self.flavour)
            if mode is not None:
                self.set_mode(mode)
            return []
        out = self.server.handle(msg, self._wall())
        if isinstance(msg, MissionSetCurrent) and out:
            out = [self._mission_current() if isinstance(m, MissionCurrent) else m for m in out]
        return out

    def _for_me(self, msg) -> bool:
        return msg.target_system in (0, self.system_id) and \
            msg.target_component in (0, self.component_id)

    def _ack(self, msg: CommandLong, result: int) -> CommandAck:
        return CommandAck(command=msg.command, result=result, target_system=msg.src_system,
                          target_component=msg.src_component)

    def _on_command(self, msg: CommandLong) -> list[Message]:
        cmd = msg.command
        if cmd == MavCmd.DO_SET_MISSION_CURRENT:
            return self.server.handle(msg, self._wall())
        if cmd == MavCmd.DO_SET_MODE:
            sub = int(msg.param3) if self.flavour == ServerFlavour.PX4 else None
            mode = mode_from_custom(int(msg.param2), self.flavour, sub)
            if mode is None:
                return [self._ack(msg, MavResult.DENIED)]
            self.set_mode(mode)
            return [self._ack(msg, MavResult.ACCEPTED)]
        if cmd == MavCmd.MISSION_START:
            nav = self._nav_items(self.server.mission())
            first = int(msg.param1)
            idx = next((i for i, n in enumerate(nav) if n.seq >= first), None)
            if idx is None:
                return [self._ack(msg, MavResult.DENIED)]
            if self.mode is not Mode.AUTO:
                self.set_mode(Mode.AUTO)
            self._start_route(nav, idx)
            return [self._ack(msg, MavResult.ACCEPTED)]
        if cmd == MavCmd.SET_MESSAGE_INTERVAL:
            name = next((n for n, i in MSG_ID.items() if i == int(msg.param1)), None)
            if name is None or name not in self._periods:
                return [self._ack(msg, MavResult.UNSUPPORTED)]
            us = msg.param2
            if us == 0:
                self._periods[name] = DEFAULT_PERIODS_S[name]
            elif us < 0:
                self._periods[name] = math.inf
            else:
                self._periods[name] = us / 1e6
            self._next_due[name] = self.t_s
            return [self._ack(msg, MavResult.ACCEPTED)]
        if cmd in (MavCmd.REQUEST_MESSAGE, MAV_CMD_GET_HOME_POSITION):
            wanted = int(msg.param1) if cmd == MavCmd.REQUEST_MESSAGE else MSG_ID["HOME_POSITION"]
            reply = self._one_message(wanted)
            if reply is None:
                return [self._ack(msg, MavResult.UNSUPPORTED)]
            return [self._ack(msg, MavResult.ACCEPTED), reply]
        if cmd == MavCmd.COMPONENT_ARM_DISARM:
            # Airborne: stays armed. Arming is a no-op, disarming in flight is refused.
            return [self._ack(msg, MavResult.ACCEPTED if msg.param1 >= 0.5 else MavResult.DENIED)]
        return [self._ack(msg, MavResult.UNSUPPORTED)]

    def _one_message(self, msg_id: int) -> Message | None:
        if msg_id == MSG_ID["HOME_POSITION"]:
            o = self.scenario.origin
            return HomePosition(lat_deg=o.lat_deg, lon_deg=o.lon_deg, alt_m=o.alt_m,
                                time_usec=int(self.clock.unix_s(self.t_s) * 1e6))
        builders = {MSG_ID["GLOBAL_POSITION_INT"]: self._global_position,
                    MSG_ID["ATTITUDE"]: self._attitude, MSG_ID["VFR_HUD"]: self._vfr_hud,
                    MSG_ID["SYS_STATUS"]: self._sys_status, MSG_ID["HEARTBEAT"]: self._heartbeat,
                    MSG_ID["MISSION_CURRENT"]: self._mission_current}
        b = builders.get(msg_id)
        return b() if b else None

    # -- parameters ----------------------------------------------------------------------

    def param_value(self, spec: ParamSpec) -> float:
        return getattr(self.limits, spec.field) * spec.scale * spec.sign

    def _param_msg(self, i: int) -> ParamValue:
        spec = self._params[i]
        return ParamValue(param_id=spec.name, param_value=self.param_value(spec),
                          param_type=MavParamType.REAL32, param_count=len(self._params),
                          param_index=i)

    def set_param(self, name: str, value: float) -> bool:
        """Set a parameter by name; False if unknown or out of range (nothing changes)."""
        for spec in self._params:
            if spec.name == name:
                if not (spec.lo <= value <= spec.hi) or not math.isfinite(value):
                    self.statustext(f"{name} {value:g} out of range", MavSeverity.WARNING)
                    return False
                new = replace(self.limits, **{spec.field: value / spec.scale * spec.sign})
                self.limits = new
                self.model.set_limits(new)
                self.guidance.limits = new
                self.statustext(f"{name} set to {value:g}")
                return True
        return False

    def _on_param(self, msg) -> list[Message]:
        if isinstance(msg, ParamRequestList):
            return [self._param_msg(i) for i in range(len(self._params))]
        names = [p.name for p in self._params]
        if isinstance(msg, ParamRequestRead):
            if msg.param_index >= 0:
                i = msg.param_index if msg.param_index < len(names) else None
            else:
                i = names.index(msg.param_id) if msg.param_id in names else None
            return [] if i is None else [self._param_msg(i)]
        # PARAM_SET: answered with the (new or unchanged) value, as autopilots do
        if msg.param_id not in names:
            return []
        self.set_param(msg.param_id, float(msg.param_value))
        return [self._param_msg(names.index(msg.param_id))]

    # -- telemetry -----------------------------------------------------------------------

    def _telemetry(self, t: float) -> Out:
        out: Out = []
        builders = {"HEARTBEAT": self._heartbeat, "SYS_STATUS": self._sys_status,
                    "GLOBAL_POSITION_INT": self._global_position, "ATTITUDE": self._attitude,
                    "VFR_HUD": self._vfr_hud, "MISSION_CURRENT": self._mission_current}
        for name, period in self._periods.items():
            if t + 1e-9 >= self._next_due[name]:
                out.append((None, builders[name]()))
                nd = self._next_due[name] + period
                self._next_due[name] = nd if nd > t else t + period
        return out

    def heartbeat(self) -> Heartbeat:
        """The HEARTBEAT describing the vehicle now."""
        return self._heartbeat()

    def position_report(self) -> list[Message]:
        """GLOBAL_POSITION_INT and ATTITUDE now (sent while frozen before sim t = 0)."""
        return [self._global_position(), self._attitude()]

    def _heartbeat(self) -> Heartbeat:
        return Heartbeat(type=MavType.FIXED_WING,
                         autopilot=MavAutopilot.ARDUPILOTMEGA
                         if self.flavour == ServerFlavour.ARDUPILOT else MavAutopilot.PX4,
                         base_mode=BASE_MODE, custom_mode=custom_mode_for(self.mode, self.flavour),
                         system_status=MavState.ACTIVE)

    def _sys_status(self) -> SysStatus:
        sensors = 0x1 | 0x2 | 0x4 | 0x8 | 0x20 | 0x8000  # gyro acc mag baro gps motors
        return SysStatus(sensors_present=sensors, sensors_enabled=sensors,
                         sensors_health=sensors, load_pct=10.0, voltage_battery_v=12.6,
                         battery_remaining_pct=100)

    def _boot_ms(self) -> int:
        return round(self.t_s * 1000.0) & 0xFFFFFFFF

    def _global_position(self) -> GlobalPositionInt:
        s = self.state
        lat, lon, alt = enu_km_to_geodetic(s.x_km, s.y_km, s.z_km, self.scenario.origin)
        ve, vn, vu = s.velocity_enu_m_s
        return GlobalPositionInt(time_boot_ms=self._boot_ms(), lat_deg=lat, lon_deg=lon,
                                 alt_m=alt, relative_alt_m=alt - self.scenario.origin.alt_m,
                                 vx_m_s=vn, vy_m_s=ve, vz_m_s=-vu,
                                 hdg_deg=round(s.heading_deg, 2) % 360.0)

    def _attitude(self) -> Attitude:
        s = self.state
        yaw = math.radians(s.heading_deg)
        if yaw > math.pi:
            yaw -= 2 * math.pi
        return Attitude(time_boot_ms=self._boot_ms(), roll_rad=s.roll_rad, pitch_rad=s.pitch_rad,
                        yaw_rad=yaw, rollspeed_rad_s=s.roll_rate_rad_s,
                        pitchspeed_rad_s=s.pitch_rate_rad_s,
                        yawspeed_rad_s=-s.course_rate_rad_s)

    def _vfr_hud(self) -> VfrHud:
        s = self.state
        _, _, alt = enu_km_to_geodetic(s.x_km, s.y_km, s.z_km, self.scenario.origin)
        return VfrHud(airspeed_m_s=s.speed_m_s, groundspeed_m_s=s.speed_m_s,
                      heading_deg=round(s.heading_deg) % 360, throttle_pct=50, alt_m=alt,
                      climb_m_s=s.velocity_enu_m_s[2])


# -- the process ---------------------------------------------------------------------------


@dataclass(frozen=True)
class VehicleConfig:
    """``python -m sim vehicle`` options, validated once."""

    scenario: Scenario
    connect: tuple[str, ...]
    speedup: float = 1.0
    flavour: ServerFlavour = ServerFlavour.ARDUPILOT
    system_id: int = 1
    component_id: int = MavComponent.AUTOPILOT1
    t0_unix: float | None = None
    initial_mission: tuple[MissionItemInt, ...] = ()
    duration_s: float | None = None  # sim seconds to run, None: until stopped
    idle_wall_s: float = 0.002  # the loop's sleep between passes, wall seconds
    mission_log: str | None = None  # JSON lines: every accepted mission (sim time, items)
    signing: object | None = None  # link.signing.SigningConfig: every link signed
    params: tuple[ParamSpec, ...] | None = None  # the parameters answered; None: the flavour's
    airframe: AirframeLimits | None = None  # what it flies by; None: the scenario's vehicle
    # lock-step (docs/sim.md, "Lock-step replay"): the links whose peers take part, in the
    # order they are stepped; the first step's sim time (negative: frozen at the start
    # before t = 0) and the step, s. Empty: the vehicle runs on the SimClock (real time)
    lockstep: tuple[int, ...] = ()
    lockstep_start_s: float = 0.0
    lockstep_step_s: float = 0.05

    def __post_init__(self) -> None:
        if not self.connect:
            raise ValueError("at least one --connect URL")
        if not self.speedup > 0:
            raise ValueError("--speedup must be > 0")
        if not 1 <= self.system_id <= 255:
            raise ValueError("--sysid must be 1..255")
        if any(not 0 <= i < len(self.connect) for i in self.lockstep):
            raise ValueError(f"--lockstep: a link index 0..{len(self.connect) - 1} (the "
                             f"--connect URLs, in order)")
        if not self.lockstep_step_s > 0:
            raise ValueError("--lockstep-step must be > 0")


def run_vehicle(config: VehicleConfig, stop: threading.Event | None = None) -> int:
    """The vehicle process: returns an exit code. ``stop`` (or SIGTERM/SIGINT) ends it."""
    from stealth_onboard.link.connection import Connection  # pymavlink underneath

    stop = stop or threading.Event()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: stop.set())
    lockstep_clock = None
    if config.lockstep:  # sim time is the steps': a manual clock the loop moves on
        lockstep_clock = ManualClock(config.lockstep_start_s, 1.0, config.t0_unix or 0.0)
    clock = lockstep_clock or SimClock(config.speedup, config.t0_unix)
    ap = SimAutopilot(config.scenario, flavour=config.flavour, system_id=config.system_id,
                      component_id=config.component_id, clock=clock, params=config.params,
                      airframe=config.airframe)
    mission_log = open(config.mission_log, "a") if config.mission_log else None  # noqa: SIM115
    if mission_log is not None:
        def log_mission(t_s: float, items: tuple) -> None:
            mission_log.write(json.dumps({"t_s": t_s, "items": [
                [int(i.seq), int(i.command), int(i.frame), float(i.lat_deg), float(i.lon_deg),
                 float(i.alt_m)] for i in items]}) + "\n")
            mission_log.flush()

        ap.on_accepted = log_mission
    if config.initial_mission:
        ap.preload(config.initial_mission)
    conns = [Connection(url, source_system=config.system_id,
                        source_component=config.component_id, signing=config.signing)
             for url in config.connect]
    log.info("vehicle sysid %d %s on %s, x%g, t0_unix %.3f", config.system_id,
             config.flavour.value, ", ".join(config.connect), config.speedup, clock.t0_unix)

    def send(out: Out) -> None:
        for link, m in out:
            targets = conns if link is None else [conns[link]]
            for c in targets:
                try:
                    c.send(m)
                except OSError as exc:  # an udpout peer not there yet
                    log.debug("send on %s failed: %s", c.url, exc)

    if config.lockstep:
        try:
            return _lockstep_loop(config, stop, ap, lockstep_clock, conns, send)
        finally:
            for c in conns:
                c.close()
            if mission_log is not None:
                mission_log.close()
    next_beat = 0.0
    try:
        while not stop.is_set():
            for i, c in enumerate(conns):
                for m in c.poll():
                    send(ap.handle(m, i))
            now = clock.now()
            if now < 0.0:
                # Before sim t = 0 (a future --t0-unix): frozen at the start state; answers
                # every request, and sends its heartbeat and where it is at 1 Hz wall time
                # (a companion can plan before the clock starts).
                if time.monotonic() >= next_beat:  # wall: a companion not up yet
                    send([(None, m) for m in (ap.heartbeat(), *ap.position_report())])
                    next_beat = time.monotonic() + 1.0  # wall: (see above)
            else:
                send(ap.advance_to(now))
            send(ap.tick())
            if config.duration_s is not None and now >= config.duration_s:
                break
            time.sleep(config.idle_wall_s)  # wall: the loop's pause between polls
    finally:
        for c in conns:
            c.close()
        if mission_log is not None:
            mission_log.close()
    return 0


LOCKSTEP_RESEND_WALL_S = 0.5
"""Wall seconds without LOCKSTEP_DONE after which a LOCKSTEP_STEP is sent again at most (a
lost datagram); the participant answers a repeated step again."""
LOCKSTEP_FIRST_RESEND_WALL_S = 0.02
"""... and the first re-send, after which the wait doubles up to LOCKSTEP_RESEND_WALL_S: on a
lossy link a lost STEP or DONE then costs tens of ms, not half a second (2400 steps of a
replay at 20 % loss lose some 800), while a participant busy planning gets a few copies."""


def _lockstep_loop(config: VehicleConfig, stop: threading.Event, ap: SimAutopilot,
                   clock: ManualClock, conns, send) -> int:
    """The vehicle as the owner of the lock-step clock: at each step it flies to the step's
    time (frozen at the start before t = 0, sending its heartbeat and position every sim
    second), sends the telemetry due, then LOCKSTEP_STEP to the participants of
    ``config.lockstep``, answering every request (mission protocol, parameters, commands)
    while it waits for their LOCKSTEP_DONE. Once each has answered a step, all are stepped at
    once (the step takes the slowest one's time, not the sum); until then one at a time, in
    order (a participant's start-up exchange reads its link: docs/protocol.md)."""
    from stealth_onboard.clock import MONOTONIC
    from stealth_onboard.link.errors import LinkTimeout
    from stealth_onboard.link.messages import LockstepDone, LockstepStep

    t0, dt = config.lockstep_start_s, config.lockstep_step_s
    k = 0
    next_beat = -math.inf
    joined: set[int] = set()  # participants that have answered a step

    def step_all(links: list[int], step: LockstepStep) -> None:
        for link in links:
            conns[link].send(step)
        sent = MONOTONIC.now()  # wall: the re-send timer of the links
        resend_s = LOCKSTEP_FIRST_RESEND_WALL_S
        waiting = list(links)
        while waiting and not stop.is_set():
            link = waiting[0]  # wait on one link (the daemon's first), read them all
            try:
                first = [conns[link].recv(0.01)]
            except LinkTimeout:
                first = []
            for i, c in enumerate(conns):
                for m in (first if i == link else []) + c.poll():
                    if isinstance(m, LockstepDone):
                        if m.step == step.step and i in waiting:
                            waiting.remove(i)
                        continue
                    send(ap.handle(m, i))
            send(ap.tick())
            if waiting and MONOTONIC.now() - sent > resend_s:
                for w in waiting:
                    conns[w].send(step)
                if not joined.issuperset(waiting):  # still starting: looks for the vehicle
                    send([(None, m) for m in (ap.heartbeat(), *ap.position_report())])
                sent = MONOTONIC.now()
                resend_s = min(2.0 * resend_s, LOCKSTEP_RESEND_WALL_S)
        joined.update(links)

    while not stop.is_set():
        t = t0 + k * dt
        clock.set(max(t, clock.now()))
        if t < 0.0:
            if t >= next_beat - 1e-9:
                send([(None, m) for m in (ap.heartbeat(), *ap.position_report())])
                next_beat = t + 1.0
        else:
            send(ap.advance_to(t))
        send(ap.tick())
        step = LockstepStep(time_usec=round(t * 1e6), step=k)
        if joined.issuperset(config.lockstep):
            step_all(list(config.lockstep), step)
        else:
            for link in config.lockstep:
                step_all([link], step)
        if config.duration_s is not None and t >= config.duration_s:
            break
        k += 1
    return 0
