"""The start-up exchange with the vehicle: found, home, parameters, mission, goal.

:class:`Handshake` holds the steps the daemon runs once before its first cycle (and the
mission download it repeats when the mission on the vehicle is unknown). Each step returns
what it learnt; the daemon keeps it. The link is reached through the callables the daemon
gives (send, wait for a message, STATUSTEXT, event), so the steps share its dispatching: a
THREAT_REPORT or telemetry arriving meanwhile is handled as in a cycle.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ..link.messages import (
    CommandLong,
    HomePosition,
    MavCmd,
    MavSeverity,
    Message,
    ParamRequestRead,
    ParamSet,
    ParamValue,
    set_message_interval,
)
from ..link.mission_client import MissionClient, MissionError
from ..physics.limits import VehicleLimits
from .config import BANK_LIMIT_PARAMS, DaemonConfig, GoalConfig
from .mission_swap import VehicleMission, mission_from_items
from .vehicle import VehicleView

log = logging.getLogger(__name__)

#: the bank-limit parameters of each autopilot family, newest first (units: BANK_LIMIT_PARAMS)
BANK_PARAMS = {"ardupilot": ("ROLL_LIMIT_DEG", "LIM_ROLL_CD"), "px4": ("FW_R_LIM",)}
#: the cruise-speed parameters of each family, newest first: (name, factor to m/s). ArduPilot
#: Plane 4.5 AIRSPEED_CRUISE (m/s), older Plane TRIM_ARSPD_CM (cm/s); PX4 FW_AIRSPD_TRIM (m/s)
SPEED_PARAMS = {"ardupilot": (("AIRSPEED_CRUISE", 1.0), ("TRIM_ARSPD_CM", 0.01)),
                "px4": (("FW_AIRSPD_TRIM", 1.0),)}
CRUISE_SPEED_RANGE_M_S = (3.0, 5000.0 / 3.6)
"""A cruise speed read outside this range (m/s) is not planned with (the config's is)."""
BANK_RANGE_DEG = (5.0, 85.0)
"""A bank limit read outside this range (deg) is not planned with (the config's is)."""
STREAM_HZ = 5.0
"""Rate (vehicle time) asked for GLOBAL_POSITION_INT and ATTITUDE."""


class StartupError(Exception):
    """The daemon could not start (no vehicle, no origin...): the message says why."""


@dataclass
class Handshake:
    """The start-up steps, on the daemon's link (see the module docstring)."""

    options: object  # the daemon's DaemonOptions (vehicle_timeout_s, goal_lla)
    vehicle: VehicleView
    clock: Callable[[], float]
    send: Callable[[Message], None]
    say: Callable[..., None]  # (text, severity): rate-limited STATUSTEXT
    event: Callable[..., None]  # (kind, **fields): a summary event
    wait_messages: Callable[..., Message | None]  # (until_s, want): dispatch until want(msg)
    mission_client: Callable[[], MissionClient]

    @property
    def home_first(self) -> bool:
        """The vehicle's mission begins with home at seq 0 (ArduPilot)."""
        return self.vehicle.flavour == "ardupilot"

    def wait_for_vehicle(self) -> None:
        timeout_s = self.options.vehicle_timeout_s
        got = self.wait_messages(self.clock() + timeout_s,
                                 lambda m: self.vehicle.last_heartbeat_s is not None
                                 and self.vehicle.is_vehicle(m))
        if got is None:
            raise StartupError(f"no HEARTBEAT from the vehicle {self.vehicle.sysid}/"
                               f"{self.vehicle.compid} within {timeout_s} s")
        log.info("event=vehicle_found autopilot=%s flavour=%s", self.vehicle.autopilot,
                 self.vehicle.flavour)

    def request_streams(self) -> None:
        """Ask for position and attitude at STREAM_HZ (SET_MESSAGE_INTERVAL): enough to follow
        the vehicle, and no more than the loop needs to decode."""
        for msg_id in (33, 30):  # GLOBAL_POSITION_INT, ATTITUDE
            self.send(set_message_interval(target_system=self.vehicle.sysid,
                                           target_component=self.vehicle.compid,
                                           message_id=msg_id, interval_s=1.0 / STREAM_HZ))

    def home_origin(self):
        """The vehicle's home position as the local frame's origin (MAV_CMD_REQUEST_MESSAGE)."""
        from ..scenario import Origin

        for _ in range(5):
            self.send(CommandLong(target_system=self.vehicle.sysid,
                                  target_component=self.vehicle.compid,
                                  command=MavCmd.REQUEST_MESSAGE, param1=242))
            got = self.wait_messages(self.clock() + 1.0,
                                     lambda m: isinstance(m, HomePosition))
            if got is not None:
                log.info("event=origin_from_home lat=%.7f lon=%.7f alt=%.1f", got.lat_deg,
                         got.lon_deg, got.alt_m)
                return Origin(got.lat_deg, got.lon_deg, got.alt_m)
        raise StartupError("no origin in the configuration and no HOME_POSITION from the "
                           "vehicle")

    def read_param(self, name: str) -> float | None:
        for _ in range(3):
            self.send(ParamRequestRead(target_system=self.vehicle.sysid,
                                       target_component=self.vehicle.compid, param_id=name))
            got = self.wait_messages(self.clock() + 1.0, lambda m: isinstance(m, ParamValue)
                                     and m.param_id == name)
            if got is not None:
                return float(got.param_value)
        return None

    def check_bank_limit(self, config: DaemonConfig) -> float | None:
        """Read the autopilot's bank limit (deg, None if unread); report a mismatch with
        ``config.limits``; set it if the policy allows."""
        ours = config.limits.max_roll_deg
        family = BANK_PARAMS.get(self.vehicle.flavour, BANK_PARAMS["ardupilot"])
        configured = config.bank_limit.param
        names = (configured, *(n for n in family if n != configured))
        for name in names:
            scale = BANK_LIMIT_PARAMS[name][1]
            value = self.read_param(name)
            if value is None:
                continue
            bank_deg = value * scale
            log.info("event=bank_limit param=%s deg=%.1f planned=%.1f", name, bank_deg, ours)
            if abs(bank_deg - ours) < 0.5:
                return bank_deg
            if config.bank_limit.policy == "set":
                self.send(ParamSet(target_system=self.vehicle.sysid,
                                   target_component=self.vehicle.compid, param_id=name,
                                   param_value=ours / scale))
                got = self.wait_messages(self.clock() + 2.0, lambda m, n=name: isinstance(
                    m, ParamValue) and m.param_id == n)
                if got is not None and abs(got.param_value * scale - ours) < 0.5:
                    self.say(f"{name} set to {ours:g}", MavSeverity.NOTICE)
                    return ours
            if bank_deg > ours:  # the planner keeps ours: the stealth limit
                self.say(f"{name} {bank_deg:g} > config {ours:g} deg", MavSeverity.WARNING)
            else:  # the vehicle turns no tighter than its limit: planned with it
                self.say(f"{name} {bank_deg:g} < config {ours:g}: planning "
                         f"{bank_deg:g} deg", MavSeverity.WARNING)
            return bank_deg
        self.say("bank limit parameter not readable", MavSeverity.WARNING)
        return None

    def check_cruise_speed(self, configured: VehicleLimits,
                           tolerance_pct: float) -> float | None:
        """Read the autopilot's cruise speed (m/s; SPEED_PARAMS, newest name first; None if
        not read or unusable): the vehicle flies it, so the planner is given it
        (:meth:`plan_with_airframe`); the configured ``vehicle.speed_km_h`` is only checked
        against it. A difference beyond ``tolerance_pct`` is reported."""
        ours = configured.speed_m_s
        family = SPEED_PARAMS.get(self.vehicle.flavour, SPEED_PARAMS["ardupilot"])
        for name, scale in family:
            value = self.read_param(name)
            if value is None:
                continue
            speed = value * scale
            lo, hi = CRUISE_SPEED_RANGE_M_S
            if not (math.isfinite(speed) and lo <= speed <= hi):
                log.warning("event=cruise_speed_unusable param=%s value=%r planned_m_s=%.2f",
                            name, value, ours)
                self.say(f"{name} {value:g} unusable: planning {ours:.1f} m/s",
                         MavSeverity.WARNING)
                return None
            off_pct = 100.0 * abs(speed - ours) / ours
            mismatch = off_pct > tolerance_pct
            log.log(logging.WARNING if mismatch else logging.INFO,
                    "event=cruise_speed param=%s m_s=%.2f configured_m_s=%.2f off_pct=%.1f "
                    "tolerance_pct=%g mismatch=%s", name, speed, ours, off_pct,
                    tolerance_pct, mismatch)
            if mismatch:
                self.say(f"{name} {speed:.1f} m/s != config {ours:.1f}", MavSeverity.WARNING)
            return speed
        log.warning("event=cruise_speed_unread params=%s planned_m_s=%.2f",
                    ",".join(n for n, _ in family), ours)
        self.say(f"cruise speed not read: planning {ours:.1f} m/s", MavSeverity.WARNING)
        return None

    def plan_with_airframe(self, config: DaemonConfig, configured: VehicleLimits,
                           cruise_speed_m_s: float | None,
                           bank_limit_deg: float | None) -> DaemonConfig:
        """``config`` with the limits the planner is given: the vehicle's cruise speed (when
        read) and the lower of the configured bank limit and the vehicle's (it turns no
        tighter than its own limit; a higher one is not planned with, the configured one is
        the stealth limit). The turn radius r_min follows from both."""
        lim = configured
        speed = lim.speed_m_s if cruise_speed_m_s is None else cruise_speed_m_s
        roll = lim.max_roll_deg
        if (bank_limit_deg is not None
                and BANK_RANGE_DEG[0] <= bank_limit_deg <= BANK_RANGE_DEG[1]):
            roll = min(roll, bank_limit_deg)
        planned = replace(lim, speed_m_s=float(speed), max_roll_deg=float(roll))
        log.info("event=planning_limits speed_m_s=%.2f max_roll_deg=%.1f r_min_km=%.3f "
                 "configured_speed_m_s=%.2f configured_max_roll_deg=%.1f", planned.speed_m_s,
                 planned.max_roll_deg, planned.min_turn_radius_km, lim.speed_m_s,
                 lim.max_roll_deg)
        self.event("planning_limits", speed_m_s=round(planned.speed_m_s, 3),
                   max_roll_deg=round(planned.max_roll_deg, 2),
                   r_min_km=round(planned.min_turn_radius_km, 4))
        return replace(config, limits=planned)

    def load_mission(self, origin) -> VehicleMission | None:
        """The mission on the vehicle (None when the download failed: told, not raised)."""
        try:
            items = self.mission_client().download()
        except MissionError as exc:
            log.warning("event=mission_download_failed error=%r", str(exc))
            self.say("mission download failed", MavSeverity.WARNING)
            return None
        mission = mission_from_items(items, origin, self.home_first)
        log.info("event=mission_found items=%d waypoints=%d", len(items),
                 len(mission.waypoints_km))
        return mission

    def resolve_goal(self, config: DaemonConfig, mission: VehicleMission | None,
                     origin) -> DaemonConfig:
        """``config`` with its goal: ``--goal``, else the configured one, else the vehicle
        mission's last waypoint (unchanged, and told, when there is none)."""
        from ..geo import geodetic_to_enu_km

        if self.options.goal_lla is not None:
            x, y, z = geodetic_to_enu_km(*self.options.goal_lla, origin)
            goal = GoalConfig(x, y, z)
        elif config.goal is not None:
            return config
        elif mission is not None and mission.goal_km is not None:
            x, y, z = (float(v) for v in mission.goal_km)
            goal = GoalConfig(x, y, z)
        else:
            self.say("no goal: waiting", MavSeverity.WARNING)
            return config
        if not config.region.contains(np.array(goal.xyz_km))[0]:
            raise StartupError(f"goal {np.round(goal.xyz_km, 3).tolist()} km is outside the "
                               f"region {config.region.describe()}")
        log.info("event=goal x_km=%.3f y_km=%.3f z_km=%.3f", *goal.xyz_km)
        return replace(config, goal=goal)
