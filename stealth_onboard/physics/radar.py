"""Detection by one radar: eq. 7 (instantaneous) and eq. 8 (accumulated over s scans).

SI units throughout: range in metres, RCS in m^2. ``c2`` has units of m^-2 (sigma / R^4), ``c1``
is dimensionless. With ``c2 = sigma_ref / R50^4`` the instantaneous probability is exactly 0.5
at range R50 for a target of RCS sigma_ref; ``c1`` sets how steeply it falls around R50.
"""

from __future__ import annotations

import numpy as np


def instantaneous_detection(range_m, rcs_m2, c1, c2):
    """Instantaneous detection probability P_t of eq. 7.

    P_t = 1 / (1 + (c2 R^4 / sigma)^c1), computed in log space so that it neither overflows far
    away nor divides by zero at the radar (R = 0 gives P_t = 1).
    """
    r = np.asarray(range_m, dtype=float)
    with np.errstate(divide="ignore"):
        log_ratio = np.log(c2) + 4.0 * np.log(r) - np.log(rcs_m2)
    z = np.asarray(c1) * log_ratio
    # 1 / (1 + e^z), stable for both signs of z.
    return np.where(z > 0, np.exp(-np.abs(z)) / (1.0 + np.exp(-np.abs(z))),
                    1.0 / (1.0 + np.exp(-np.abs(z))))


def accumulated_detection(p_t, scans: int):
    """Eq. 8 for s scans taken at the same point: P_D = 1 - (1 - P_t)^s.

    This is the default scan model: the radar scans the vehicle ``scans`` times while it is at
    the evaluated point, each scan independent with probability P_t.
    """
    if scans < 1:
        raise ValueError(f"scans must be >= 1, got {scans}")
    with np.errstate(divide="ignore"):  # P_t = 1 gives log(0) = -inf and P_D = 1, exactly
        return -np.expm1(scans * np.log1p(-np.clip(p_t, 0.0, 1.0)))


def accumulated_detection_over(p_scans, axis: int = -1):
    """Eq. 8 in its general form: P_D = 1 - prod_i (1 - p_i) over the scans along ``axis``."""
    return 1.0 - np.prod(1.0 - np.asarray(p_scans, dtype=float), axis=axis)


def c2_for_r50(rcs_ref_m2: float, r50_m: float) -> float:
    """The c2 of eq. 7 that puts P_t = 0.5 at range ``r50_m`` for RCS ``rcs_ref_m2``, m^-2."""
    return rcs_ref_m2 / r50_m**4


def range_for_probability(p_t, rcs_m2, c1, c2):
    """Range (m) at which eq. 7 gives instantaneous probability ``p_t`` (inverse of eq. 7)."""
    p = np.asarray(p_t, dtype=float)
    return (np.asarray(rcs_m2) / c2 * ((1.0 - p) / p) ** (1.0 / np.asarray(c1))) ** 0.25


def detection_range_m(rcs_m2, c1, c2, scans: int = 1, p_d: float = 0.5):
    """Range (m) inside which eq. 8 over ``scans`` scans gives P_D >= ``p_d`` for RCS ``rcs_m2``."""
    p_t = 1.0 - (1.0 - p_d) ** (1.0 / scans)
    return range_for_probability(p_t, rcs_m2, c1, c2)
