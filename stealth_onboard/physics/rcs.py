"""Radar cross section models: the dynamic ellipsoid RCS of eq. 6, a table, a constant.

Every model is a callable ``sigma(aspect_rad, roll_rad) -> rcs_m2`` on numpy arrays of any
broadcastable shape, with a ``describe()`` giving its parameters for reports.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:  # imported where a table is built: it is 1-2 s of every process's start
    from scipy.interpolate import RegularGridInterpolator


class RcsModel(Protocol):
    def __call__(self, aspect_rad, roll_rad) -> np.ndarray: ...

    def describe(self) -> dict: ...


def ellipsoid_rcs(aspect_rad, roll_rad, a_m: float, b_m: float, c_m: float):
    """Ellipsoid RCS sigma(lambda, theta) of eq. 6, m^2.

    sigma = pi a^2 b^2 c^2 / (a^2 sin^2(l) cos^2(t) + b^2 sin^2(l) sin^2(t) + c^2 cos^2(l))^2

    with lambda the aspect (rad, 0 = nose-on), theta the roll (rad) and the semi-axes a, b, c
    in metres. Nose-on (lambda = 0) it is pi a^2 b^2 / c^2; broadside level (lambda = pi/2,
    theta = 0) pi b^2 c^2 / a^2; broadside at 90 deg bank pi a^2 c^2 / b^2.
    """
    s2 = np.sin(aspect_rad) ** 2
    c2 = 1.0 - s2
    st2 = np.sin(roll_rad) ** 2
    ct2 = 1.0 - st2
    a2, b2, cc2 = a_m * a_m, b_m * b_m, c_m * c_m
    den = a2 * s2 * ct2 + b2 * s2 * st2 + cc2 * c2
    return np.pi * a2 * b2 * cc2 / (den * den)


@dataclass(frozen=True, slots=True)
class EllipsoidRcs:
    """Eq. 6 with semi-axes a, b, c in metres."""

    a_m: float
    b_m: float
    c_m: float

    def __call__(self, aspect_rad, roll_rad):
        return ellipsoid_rcs(aspect_rad, roll_rad, self.a_m, self.b_m, self.c_m)

    def log_rcs_from_cos2(self, cos2_aspect, roll_rad):
        """ln sigma of eq. 6 from cos^2(lambda) directly (no trigonometry on the aspect).

        The fast path of :meth:`NettedRadar.p_net`: sigma depends on lambda only through
        sin^2 and cos^2, which follow from a dot product of the course and the radar-to-UAV
        bearing.
        """
        st2 = np.sin(roll_rad) ** 2
        side = self.a_m**2 * (1.0 - st2) + self.b_m**2 * st2
        den = (1.0 - cos2_aspect) * side + self.c_m**2 * cos2_aspect
        return np.log(np.pi * self.a_m**2 * self.b_m**2 * self.c_m**2) - 2.0 * np.log(den)

    def describe(self) -> dict:
        return {"model": "ellipsoid", "a": self.a_m, "b": self.b_m, "c": self.c_m}


@dataclass(frozen=True, slots=True)
class ConstantRcs:
    """A constant RCS, m^2: the conventional planner's assumption, for comparison."""

    sigma_m2: float

    def __call__(self, aspect_rad, roll_rad):
        shape = np.broadcast_shapes(np.shape(aspect_rad), np.shape(roll_rad))
        return np.full(shape, self.sigma_m2, dtype=float)

    def log_rcs_from_cos2(self, cos2_aspect, roll_rad):
        """ln sigma, the fast path of :meth:`NettedRadar.p_net`."""
        shape = np.broadcast_shapes(np.shape(cos2_aspect), np.shape(roll_rad))
        return np.full(shape, np.log(self.sigma_m2))

    def describe(self) -> dict:
        return {"model": "constant", "sigma_m2": self.sigma_m2}


class RcsTableError(ValueError):
    """A bad RCS table file; the message names the file and what is wrong."""


@dataclass(frozen=True)
class TableRcs:
    """RCS interpolated from a measured aspect x roll grid (like the paper's Fig. 9).

    The grid is in degrees: aspect over a full or half turn, roll over a range of banks.
    Aspect is periodic (wrapped to [0, 360) and, when the table covers only [0, 180],
    mirrored, since a vehicle symmetric about its plane of symmetry has sigma(l) = sigma(-l)).
    Roll outside the table is clamped to its edges. Interpolation is linear in dBsm
    (``interpolate_db=True``, the default) because RCS varies over decades.
    """

    aspect_deg: np.ndarray
    roll_deg: np.ndarray
    rcs_m2: np.ndarray  # shape (len(aspect_deg), len(roll_deg))
    source: str = "table"
    interpolate_db: bool = True
    _interp: RegularGridInterpolator = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        from scipy.interpolate import RegularGridInterpolator

        aspect = np.asarray(self.aspect_deg, dtype=float)
        roll = np.asarray(self.roll_deg, dtype=float)
        values = np.asarray(self.rcs_m2, dtype=float)
        if values.shape != (aspect.size, roll.size):
            raise RcsTableError(f"{self.source}: grid is {values.shape}, expected "
                                f"({aspect.size} aspects, {roll.size} rolls)")
        if not (np.all(np.diff(aspect) > 0) and np.all(np.diff(roll) > 0)):
            raise RcsTableError(f"{self.source}: aspect and roll must be strictly increasing")
        if not np.all(np.isfinite(values)) or np.any(values <= 0):
            raise RcsTableError(f"{self.source}: every RCS value must be a positive number")
        if aspect[0] < 0 or aspect[-1] > 360:
            raise RcsTableError(f"{self.source}: aspect_deg must lie within [0, 360]")
        grid_values = 10.0 * np.log10(values) if self.interpolate_db else values
        interp = RegularGridInterpolator((aspect, roll), grid_values, method="linear",
                                         bounds_error=False, fill_value=None)
        object.__setattr__(self, "_interp", interp)

    @property
    def half_turn(self) -> bool:
        return float(np.max(self.aspect_deg)) <= 180.0

    def __call__(self, aspect_rad, roll_rad):
        aspect = np.mod(np.rad2deg(aspect_rad), 360.0)
        if self.half_turn:
            aspect = np.where(aspect > 180.0, 360.0 - aspect, aspect)
        aspect = np.clip(aspect, self.aspect_deg[0], self.aspect_deg[-1])
        roll = np.clip(np.rad2deg(roll_rad), self.roll_deg[0], self.roll_deg[-1])
        a, r = np.broadcast_arrays(aspect, roll)
        out = self._interp(np.stack([a.ravel(), r.ravel()], axis=-1)).reshape(a.shape)
        return 10.0 ** (out / 10.0) if self.interpolate_db else out

    def describe(self) -> dict:
        return {"model": "table", "source": self.source,
                "aspect_deg": [float(self.aspect_deg[0]), float(self.aspect_deg[-1])],
                "roll_deg": [float(self.roll_deg[0]), float(self.roll_deg[-1])]}

    @classmethod
    def from_csv(cls, path: str | Path, interpolate_db: bool = True) -> TableRcs:
        """Read a CSV with columns ``aspect_deg,roll_deg,rcs_m2``, one row per grid point."""
        path = Path(path)
        try:
            with path.open(newline="") as fh:
                rows = list(csv.DictReader(fh))
        except OSError as exc:
            raise RcsTableError(f"{path}: cannot read RCS table: {exc.strerror}") from exc
        need = {"aspect_deg", "roll_deg", "rcs_m2"}
        if not rows or not need <= set(rows[0]):
            raise RcsTableError(f"{path}: expected columns {sorted(need)}")
        try:
            pts = np.array([[float(r["aspect_deg"]), float(r["roll_deg"]), float(r["rcs_m2"])]
                            for r in rows])
        except (TypeError, ValueError) as exc:
            raise RcsTableError(f"{path}: every cell must be a number ({exc})") from exc
        aspects = np.unique(pts[:, 0])
        rolls = np.unique(pts[:, 1])
        if len(pts) != aspects.size * rolls.size:
            raise RcsTableError(f"{path}: rows do not form a full aspect x roll grid "
                                f"({len(pts)} rows for {aspects.size} x {rolls.size})")
        grid = np.full((aspects.size, rolls.size), np.nan)
        ia = np.searchsorted(aspects, pts[:, 0])
        ir = np.searchsorted(rolls, pts[:, 1])
        grid[ia, ir] = pts[:, 2]
        if np.isnan(grid).any():
            raise RcsTableError(f"{path}: duplicate grid points; the grid is incomplete")
        return cls(aspects, rolls, grid, source=str(path), interpolate_db=interpolate_db)
