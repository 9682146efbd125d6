"""The detection chain over many points and radars at once: eq. 1 -> 2 -> 6 -> 7 -> 8 -> 12.

:class:`NettedRadar` holds the radar constants as arrays; :meth:`NettedRadar.p_net` takes points
(km), the course and roll flown there, and which radars are active at each point, and returns
the netted detection probability P_Net per point, by the compiled kernel (:mod:`.kernel`) or
by the numpy reference path here (``backend="numpy"``, or ``STEALTH_ONBOARD_KERNEL=numpy``).
No I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import kernel, work
from .fusion import FusionRule, rank_k_probability
from .kinematics import aspect_angle, slant_range
from .radar import accumulated_detection, instantaneous_detection
from .rcs import RcsModel

_CHUNK = 4096

HIGH_DETECTION = 0.4
"""P_c, the paper's high-detection level of P_Net: the soft limit of eq. 18
(``CostWeights.p_limit``), the daemon's unsafe-mission level (``decision.unsafe_p_net``) and
the evaluation's time-above-P_c column all default to it."""


@dataclass(frozen=True)
class RadarSite:
    """One ground radar: position in km in the local frame, eq. 7 constants (c2 in m^-2)."""

    id: str
    x_km: float
    y_km: float
    z_km: float
    c1: float
    c2: float


@dataclass
class Detail:
    """Per-point, per-radar intermediate values of the chain, arrays of shape (P, M)."""

    range_km: np.ndarray
    aspect_rad: np.ndarray
    rcs_m2: np.ndarray
    p_t: np.ndarray
    p_d: np.ndarray
    active: np.ndarray
    k0: np.ndarray  # (P,)
    p_net: np.ndarray  # (P,)


@dataclass(frozen=True)
class NettedRadar:
    """A radar net: sites, the vehicle's RCS model, the scan count s and the fusion rule."""

    sites: tuple[RadarSite, ...]
    rcs: RcsModel
    scans: int = 3
    fusion: FusionRule = field(default_factory=FusionRule)

    def __post_init__(self):
        object.__setattr__(self, "_xyz_m", np.array(
            [[s.x_km, s.y_km, s.z_km] for s in self.sites], dtype=float).reshape(-1, 3) * 1000.0)
        object.__setattr__(self, "_c1", np.array([s.c1 for s in self.sites], dtype=float))
        object.__setattr__(self, "_c2", np.array([s.c2 for s in self.sites], dtype=float))
        object.__setattr__(self, "_ksites", kernel.Sites(self._xyz_m, self._c1, self._c2))
        object.__setattr__(self, "_krcs", kernel.rcs_parameters(self.rcs))
        object.__setattr__(self, "_k0s", kernel.k0_table(self.fusion, len(self.sites)))

    @property
    def ids(self) -> list[str]:
        return [s.id for s in self.sites]

    def __len__(self) -> int:
        return len(self.sites)

    def subset(self, mask) -> NettedRadar:
        """The net made of the sites where ``mask`` is true."""
        keep = tuple(s for s, m in zip(self.sites, mask, strict=True) if m)
        return NettedRadar(keep, self.rcs, self.scans, self.fusion)

    def _chain(self, points_km, course_rad, roll_rad):
        pts = np.asarray(points_km, dtype=float).reshape(-1, 3) * 1000.0
        x, y, z = pts[:, 0:1], pts[:, 1:2], pts[:, 2:3]
        rx, ry, rz = self._xyz_m[:, 0], self._xyz_m[:, 1], self._xyz_m[:, 2]
        rng = slant_range(x, y, z, rx, ry, rz)
        course = np.asarray(course_rad, dtype=float).reshape(-1, 1)
        roll = np.asarray(roll_rad, dtype=float).reshape(-1, 1)
        aspect = aspect_angle(x, y, course, rx, ry)
        sigma = self.rcs(aspect, roll)
        p_t = instantaneous_detection(rng, sigma, self._c1, self._c2)
        p_d = accumulated_detection(p_t, self.scans)
        return rng, aspect, sigma, p_t, p_d

    def _active(self, n_points: int, active) -> np.ndarray:
        if active is None:
            return np.ones((n_points, len(self.sites)), dtype=bool)
        return np.broadcast_to(np.asarray(active, dtype=bool), (n_points, len(self.sites)))

    def p_net(self, points_km, course_rad, roll_rad, active=None, backend: str | None = None,
              margin: float = 0.0, margin_cap: float = 1.0) -> np.ndarray:
        """Netted detection probability P_Net (eq. 12) at each point, shape (P,).

        ``points_km`` is (P, 3); ``course_rad`` and ``roll_rad`` are (P,) or scalars: the
        attitude flown at each point. ``active`` is (P, M) or (M,) booleans (default: all):
        an inactive radar neither detects nor counts in the M of eq. 9. ``backend``: "numba"
        (the compiled kernel; a table RCS has its P_D from the numpy chain, fused compiled)
        or "numpy" (the reference); None: :func:`.kernel.backend`'s default. ``margin``: the
        planners' pop-up margin, lifting no value above ``margin_cap``
        (:func:`.fusion.rank_k_probability`); 0 is eq. 12 itself.
        """
        n = np.asarray(points_km).reshape(-1, 3).shape[0]
        if not self.sites or n == 0:
            return np.zeros(n)
        work.add(n * len(self.sites))  # the work a WorkBudget counts
        if kernel.backend(backend) == "numba":
            return self._p_net_compiled(points_km, course_rad, roll_rad, active, margin,
                                        margin_cap)
        act = self._active(n, active)
        pts = np.asarray(points_km, dtype=float).reshape(-1, 3)
        course = np.broadcast_to(np.asarray(course_rad, dtype=float).reshape(-1), (n,))
        roll = np.broadcast_to(np.asarray(roll_rad, dtype=float).reshape(-1), (n,))
        k0 = self.fusion.threshold(act.sum(axis=1))
        out = np.empty(n)
        fast = hasattr(self.rcs, "log_rcs_from_cos2")
        for lo in range(0, n, _CHUNK):  # chunks keep the temporaries in cache
            sl = slice(lo, lo + _CHUNK)
            if fast:
                p_d = self._p_d_fast(pts[sl], course[sl], roll[sl])
            else:
                p_d = self._chain(pts[sl], course[sl], roll[sl])[-1]
            out[sl] = rank_k_probability(np.where(act[sl], p_d, 0.0), k0[sl], margin,
                                         margin_cap)
        return out

    def _p_net_compiled(self, points_km, course_rad, roll_rad, active, margin, margin_cap
                        ) -> np.ndarray:
        if self._krcs is not None:
            return kernel.p_net(self._ksites, self._krcs, self.scans, self._k0s, points_km,
                                course_rad, roll_rad, active, margin, margin_cap)
        pts = np.asarray(points_km, dtype=float).reshape(-1, 3)
        n = pts.shape[0]
        course = np.broadcast_to(np.asarray(course_rad, dtype=float).reshape(-1), (n,))
        roll = np.broadcast_to(np.asarray(roll_rad, dtype=float).reshape(-1), (n,))
        act = None if active is None else np.asarray(active, dtype=bool)
        out = np.empty(n)
        for lo in range(0, n, _CHUNK):  # the numpy RCS model, then the compiled fusion
            sl = slice(lo, lo + _CHUNK)
            a = act if act is None or act.ndim == 1 else np.broadcast_to(
                act, (n, len(self.sites)))[sl]
            out[sl] = kernel.fuse(self._chain(pts[sl], course[sl], roll[sl])[-1], a, self._k0s,
                                  margin, margin_cap)
        return out

    def _p_d_fast(self, points_km, course_rad, roll_rad):
        """P_D of eq. 8, (P, M), with the same equations as :meth:`_chain` rearranged.

        cos(lambda) = -cos(alpha - phi) is the dot product of the unit course vector and the
        radar-to-UAV bearing, so eq. 6 needs no arctan2/sin; eq. 7 is evaluated as
        P_t = 1 / (1 + e^z) with z = c1 (ln c2 + 2 ln R^2 - ln sigma), and 1 - P_t = e^z P_t;
        eq. 8 as P_D = P_t (1 + m + ... + m^(s-1)), m = 1 - P_t, which keeps its relative
        precision far from the radars (1 - m^s rounds to 0 there).
        """
        pts = np.asarray(points_km, dtype=float).reshape(-1, 3) * 1000.0
        dx = pts[:, 0:1] - self._xyz_m[:, 0]
        dy = pts[:, 1:2] - self._xyz_m[:, 1]
        dz = pts[:, 2:3] - self._xyz_m[:, 2]
        rho2 = dx * dx + dy * dy
        r2 = rho2 + dz * dz
        course = np.asarray(course_rad, dtype=float).reshape(-1, 1)
        dot = dx * np.cos(course) + dy * np.sin(course)
        with np.errstate(invalid="ignore", divide="ignore"):
            cos2 = np.where(rho2 > 0, dot * dot / rho2, 1.0)
            log_sigma = self.rcs.log_rcs_from_cos2(cos2, np.asarray(roll_rad, float).reshape(-1, 1))
            z = self._c1 * (np.log(self._c2) + 2.0 * np.log(r2) - log_sigma)
        ez = np.exp(np.minimum(z, 700.0))
        p_t = 1.0 / (1.0 + ez)
        miss = ez * p_t  # 1 - P_t per scan
        acc = np.ones_like(miss)
        power = np.ones_like(miss)
        for _ in range(self.scans - 1):  # 1 + m + ... + m^(s-1) by products: s is small
            power *= miss
            acc += power
        return p_t * acc

    def detail(self, points_km, course_rad, roll_rad, active=None) -> Detail:
        """Every intermediate value of the chain, for reports and checks."""
        n = np.asarray(points_km).reshape(-1, 3).shape[0]
        act = self._active(n, active)
        rng, aspect, sigma, p_t, p_d = self._chain(points_km, course_rad, roll_rad)
        k0 = self.fusion.threshold(act.sum(axis=1))
        p_net = (rank_k_probability(np.where(act, p_d, 0.0), k0) if self.sites
                 else np.zeros(n))
        return Detail(rng / 1000.0, aspect, sigma, p_t, p_d, act.copy(), k0, p_net)
