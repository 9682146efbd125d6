"""The box the vehicle must stay in: the region of a scenario, checked by the limits and the
planners. Pure numpy."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class Region:
    """The box the vehicle must stay in, km in the local frame (bounds inclusive)."""

    x_km: tuple[float, float]
    y_km: tuple[float, float]
    z_km: tuple[float, float]

    @property
    def lo(self) -> np.ndarray:
        return np.array([self.x_km[0], self.y_km[0], self.z_km[0]])

    @property
    def hi(self) -> np.ndarray:
        return np.array([self.x_km[1], self.y_km[1], self.z_km[1]])

    def contains(self, points_km, tol_km: float = 1e-6) -> np.ndarray:
        p = np.asarray(points_km, dtype=float).reshape(-1, 3)
        return np.all((p >= self.lo - tol_km) & (p <= self.hi + tol_km), axis=1)

    def distance_outside(self, point_km) -> float:
        p = np.asarray(point_km, dtype=float)
        return float(np.linalg.norm(np.maximum(self.lo - p, 0) + np.maximum(p - self.hi, 0)))

    def describe(self) -> str:
        return (f"x {self.x_km[0]:g}..{self.x_km[1]:g}, y {self.y_km[0]:g}..{self.y_km[1]:g}, "
                f"z {self.z_km[0]:g}..{self.z_km[1]:g} km")
