"""A kinematic fixed-wing for the software-in-the-loop sim (pure: no I/O, no clock).

The model is the paper's eq. 1 in 3D at constant speed v, with the attitude dynamics an
autopilot's inner loops would give it:

- **Coordinated turns.** The course (the paper's phi, rad from east, counter-clockwise) changes
  at ``phi' = -g tan(roll) / v`` (eq. 1 with eq. 2's ``u = g tan(roll)``). Roll is positive
  right wing down, as in MAVLink's ATTITUDE, so a positive roll turns clockwise and *lowers*
  phi. The roll follows the commanded roll at most ``roll_rate_deg_s`` (default 90 deg/s) and
  never exceeds the bank limit ``max_roll_deg``.
- **Climb.** The flight-path angle (climb angle, positive up; the sim reports it as ATTITUDE
  pitch: no angle of attack is modelled) follows its command at most ``pitch_rate_deg_s``
  (default 20 deg/s) and never exceeds ``max_pitch_deg``. Horizontal speed is ``v cos(pitch)``,
  vertical speed ``v sin(pitch)``.

A lowered limit (a parameter set in flight) is reached at the roll / pitch rate, so for
``|roll - new limit| / roll_rate`` seconds after the change the attitude can still be above the
new limit; it never exceeds the limit in force before the change.

Positions are km in the local frame (x east, y north, z up), like the rest of the project.
:meth:`FixedWing.step` integrates in sub-steps of at most ``max_substep_s`` (midpoint rule for
the course), so results do not depend on how often the caller steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from stealth_onboard.physics.kinematics import G_M_S2
from stealth_onboard.physics.limits import VehicleLimits
from stealth_onboard.physics.turns import turn_radius_km


@dataclass(frozen=True, slots=True)
class AirframeLimits:
    """What the vehicle flies by: speed and attitude limits (deg) and attitude rates (deg/s)."""

    speed_m_s: float = 500.0 / 3.6
    max_roll_deg: float = 45.0
    max_pitch_deg: float = 60.0
    roll_rate_deg_s: float = 90.0
    pitch_rate_deg_s: float = 20.0
    g_m_s2: float = G_M_S2

    def __post_init__(self) -> None:
        if not self.speed_m_s > 0:
            raise ValueError(f"speed_m_s must be > 0, got {self.speed_m_s}")
        if not 0 < self.max_roll_deg < 90:
            raise ValueError(f"max_roll_deg must be in (0, 90), got {self.max_roll_deg}")
        if not 0 < self.max_pitch_deg < 90:
            raise ValueError(f"max_pitch_deg must be in (0, 90), got {self.max_pitch_deg}")
        if not (self.roll_rate_deg_s > 0 and self.pitch_rate_deg_s > 0):
            raise ValueError("attitude rates must be > 0")

    @classmethod
    def from_vehicle_limits(cls, limits: VehicleLimits, **kw) -> AirframeLimits:
        """From a scenario's :class:`VehicleLimits` (speed, roll and pitch limits)."""
        return cls(speed_m_s=limits.speed_m_s, max_roll_deg=limits.max_roll_deg,
                   max_pitch_deg=limits.max_pitch_deg, g_m_s2=limits.g_m_s2, **kw)

    @property
    def max_roll_rad(self) -> float:
        return math.radians(self.max_roll_deg)

    @property
    def max_pitch_rad(self) -> float:
        return math.radians(self.max_pitch_deg)

    @property
    def min_turn_radius_km(self) -> float:
        """r_min = v^2 / (g tan(max roll)) (eq. 5), km."""
        return float(turn_radius_km(self.speed_m_s, self.max_roll_rad, self.g_m_s2))

    @property
    def roll_in_time_s(self) -> float:
        """Time to roll from wings level to the bank limit, s."""
        return self.max_roll_deg / self.roll_rate_deg_s


@dataclass(frozen=True, slots=True)
class AirState:
    """Vehicle state. Position km (local ENU); angles rad; ``course_rad`` is the paper's phi."""

    x_km: float
    y_km: float
    z_km: float
    course_rad: float
    pitch_rad: float = 0.0  # flight-path angle, positive up
    roll_rad: float = 0.0  # positive right wing down
    roll_rate_rad_s: float = 0.0
    pitch_rate_rad_s: float = 0.0
    course_rate_rad_s: float = 0.0
    speed_m_s: float = 500.0 / 3.6

    @property
    def xyz_km(self) -> tuple[float, float, float]:
        return (self.x_km, self.y_km, self.z_km)

    @property
    def heading_deg(self) -> float:
        """Compass heading, deg in [0, 360)."""
        return (90.0 - math.degrees(self.course_rad)) % 360.0

    @property
    def velocity_enu_m_s(self) -> tuple[float, float, float]:
        vh = self.speed_m_s * math.cos(self.pitch_rad)
        return (vh * math.cos(self.course_rad), vh * math.sin(self.course_rad),
                self.speed_m_s * math.sin(self.pitch_rad))


def wrap_pi(a: float) -> float:
    """Wrap an angle (rad) to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _toward(value: float, target: float, max_step: float) -> float:
    return value + max(-max_step, min(max_step, target - value))


class FixedWing:
    """The kinematic fixed-wing. Set :attr:`roll_cmd_rad` / :attr:`pitch_cmd_rad`, then step.

    ``limits`` may be replaced at any time (:meth:`set_limits`), e.g. by a PARAM_SET.
    """

    def __init__(self, state: AirState, limits: AirframeLimits,
                 max_substep_s: float = 0.02) -> None:
        self.limits = limits
        self.state = replace(state, speed_m_s=limits.speed_m_s)
        self.max_substep_s = max_substep_s
        self.roll_cmd_rad = 0.0
        self.pitch_cmd_rad = 0.0
        self.time_s = 0.0

    def set_limits(self, limits: AirframeLimits) -> None:
        self.limits = limits
        self.state = replace(self.state, speed_m_s=limits.speed_m_s)

    def step(self, dt_s: float) -> AirState:
        """Advance ``dt_s`` seconds with the current commands; returns the new state."""
        if dt_s < 0:
            raise ValueError("dt_s must be >= 0")
        n = max(1, math.ceil(dt_s / self.max_substep_s - 1e-9)) if dt_s > 0 else 0
        for _ in range(n):
            self._substep(dt_s / n)
        return self.state

    def _substep(self, h: float) -> None:
        lim, s = self.limits, self.state
        g, v = lim.g_m_s2, lim.speed_m_s
        roll_max, pitch_max = lim.max_roll_rad, lim.max_pitch_rad
        # The limit in force bounds the command; a roll above a just-lowered limit comes down
        # at the roll rate (it is never pushed up beyond the old one).
        roll_target = max(-roll_max, min(roll_max, self.roll_cmd_rad))
        roll = _toward(s.roll_rad, roll_target, math.radians(lim.roll_rate_deg_s) * h)
        pitch_target = max(-pitch_max, min(pitch_max, self.pitch_cmd_rad))
        pitch = _toward(s.pitch_rad, pitch_target, math.radians(lim.pitch_rate_deg_s) * h)
        roll_mid = 0.5 * (s.roll_rad + roll)
        pitch_mid = 0.5 * (s.pitch_rad + pitch)
        rate = -g * math.tan(roll_mid) / v  # eq. 1: phi' = u / v, u = g tan(roll) (eq. 2)
        course_mid = s.course_rad + 0.5 * rate * h
        vh = v * math.cos(pitch_mid)
        self.state = AirState(
            x_km=s.x_km + vh * math.cos(course_mid) * h / 1000.0,
            y_km=s.y_km + vh * math.sin(course_mid) * h / 1000.0,
            z_km=s.z_km + v * math.sin(pitch_mid) * h / 1000.0,
            course_rad=wrap_pi(s.course_rad + rate * h),
            pitch_rad=pitch,
            roll_rad=roll,
            roll_rate_rad_s=(roll - s.roll_rad) / h,
            pitch_rate_rad_s=(pitch - s.pitch_rad) / h,
            course_rate_rad_s=rate,
            speed_m_s=v,
        )
        self.time_s += h
