"""What the daemon knows of the vehicle, from its telemetry (pure: no I/O, times passed in)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..geo import geodetic_to_enu_km
from ..link.messages import (
    Attitude,
    GlobalPositionInt,
    Heartbeat,
    HomePosition,
    MavAutopilot,
    MavModeFlag,
    Message,
    MissionCurrent,
    MissionItemReached,
)

CLOCK_WINDOW_S = 3.0
"""Daemon seconds of (daemon time, time_boot_ms) pairs :attr:`VehicleView.time_scale` uses."""
FLAVOURS = {int(MavAutopilot.ARDUPILOTMEGA): "ardupilot", int(MavAutopilot.PX4): "px4"}


@dataclass
class VehicleView:
    """The autopilot as seen over MAVLink. Times are the daemon's monotonic seconds."""

    sysid: int
    compid: int
    heartbeat_timeout_s: float = 3.0
    last_heartbeat_s: float | None = None
    autopilot: int | None = None
    base_mode: int = 0
    custom_mode: int = 0
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_m: float | None = None  # AMSL
    vx_m_s: float = 0.0  # north
    vy_m_s: float = 0.0  # east
    vz_m_s: float = 0.0  # down
    position_s: float | None = None
    time_boot_ms: int = 0
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    mission_seq: int | None = None
    reached_seq: int | None = None  # the last MISSION_ITEM_REACHED
    home: HomePosition | None = None
    heartbeats: int = field(default=0)
    _clock_pairs: list = field(default_factory=list, repr=False)  # (now_s, time_boot_ms)

    def is_vehicle(self, msg: Message) -> bool:
        return msg.src_system == self.sysid and msg.src_component == self.compid

    def update(self, msg: Message, now_s: float) -> bool:
        """Take one message; True if it was the vehicle's and was used."""
        if not self.is_vehicle(msg):
            return False
        if isinstance(msg, Heartbeat):
            self.last_heartbeat_s = now_s
            self.autopilot, self.base_mode, self.custom_mode = (
                int(msg.autopilot), int(msg.base_mode), int(msg.custom_mode))
            self.heartbeats += 1
        elif isinstance(msg, GlobalPositionInt):
            self.lat_deg, self.lon_deg, self.alt_m = msg.lat_deg, msg.lon_deg, msg.alt_m
            self.vx_m_s, self.vy_m_s, self.vz_m_s = msg.vx_m_s, msg.vy_m_s, msg.vz_m_s
            self.position_s, self.time_boot_ms = now_s, int(msg.time_boot_ms)
            self._clock_pairs.append((now_s, int(msg.time_boot_ms)))
            # the last CLOCK_WINDOW_S of pairs: a count (50) spanned under 0.5 s at x20 and
            # 5 Hz, and time_scale then fell back to 1
            pairs = self._clock_pairs
            while len(pairs) > 2 and pairs[1][0] < now_s - CLOCK_WINDOW_S:
                del pairs[0]
        elif isinstance(msg, Attitude):
            self.roll_rad, self.pitch_rad, self.yaw_rad = msg.roll_rad, msg.pitch_rad, msg.yaw_rad
        elif isinstance(msg, MissionCurrent):
            self.mission_seq = int(msg.seq)
        elif isinstance(msg, MissionItemReached):
            self.reached_seq = int(msg.seq)
        elif isinstance(msg, HomePosition):
            self.home = msg
        else:
            return False
        return True

    @property
    def time_scale(self) -> float:
        """Vehicle seconds per daemon second, from the vehicle's ``time_boot_ms`` (1 on a real
        autopilot; the speed-up of a simulator running faster than real time)."""
        if len(self._clock_pairs) < 2:
            return 1.0
        (t0, b0), (t1, b1) = self._clock_pairs[0], self._clock_pairs[-1]
        if t1 - t0 < 0.5 or b1 <= b0:
            return 1.0
        return min(max((b1 - b0) / 1000.0 / (t1 - t0), 0.05), 200.0)

    def alive(self, now_s: float) -> bool:
        """A heartbeat within the timeout."""
        return (self.last_heartbeat_s is not None
                and now_s - self.last_heartbeat_s <= self.heartbeat_timeout_s)

    @property
    def flavour(self) -> str:
        """``ardupilot`` or ``px4`` from the heartbeat's autopilot field (``generic`` else)."""
        return FLAVOURS.get(self.autopilot if self.autopilot is not None else -1, "generic")

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & MavModeFlag.SAFETY_ARMED)

    @property
    def has_position(self) -> bool:
        return self.lat_deg is not None

    def course_rad(self) -> float:
        """The paper's course phi (from east, CCW) from the ground velocity, else from yaw."""
        if math.hypot(self.vx_m_s, self.vy_m_s) > 1.0:
            return math.atan2(self.vx_m_s, self.vy_m_s)  # north = vx, east = vy
        return math.pi / 2 - self.yaw_rad

    def local_km(self, origin) -> np.ndarray:
        """Position in the local frame of ``origin``, km (x east, y north, z up)."""
        x, y, z = geodetic_to_enu_km(self.lat_deg, self.lon_deg, self.alt_m, origin)
        return np.array([x, y, z], dtype=float)

    def predicted_km(self, origin, now_s: float, ahead_s: float, speed_m_s: float) -> np.ndarray:
        """Where the vehicle will be ``ahead_s`` daemon seconds after ``now_s``, straight on at
        its course from its last fix (vehicle time runs at :attr:`time_scale`)."""
        p = self.local_km(origin)
        c = self.course_rad()
        since = max(now_s - (self.position_s if self.position_s is not None else now_s), 0.0)
        d = speed_m_s * (since + ahead_s) * self.time_scale / 1000.0
        return p + np.array([d * math.cos(c), d * math.sin(c), 0.0])
