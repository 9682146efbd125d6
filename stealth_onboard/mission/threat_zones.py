"""How big a threat looks to a ground station: the radius of its fence exclusion circle.

A radar is shown as a circle of its detection range (eq. 7 and 8, through
:func:`stealth_onboard.physics.radar.detection_range_m`): the slant range inside which the
accumulated detection probability over the scenario's scans reaches ``p_d``. Using the slant
range as a horizontal radius is conservative: the circle contains every point of the detection
sphere, whatever the vehicle's altitude.

The RCS used is the largest the vehicle shows at any aspect and any roll within its roll limit
(the route's own attitudes are not known here), unless one is given.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..physics.radar import detection_range_m

__all__ = ["detection_radius_for", "worst_case_rcs_m2"]


def worst_case_rcs_m2(rcs_model, max_roll_rad: float, step_deg: float = 1.0) -> float:
    """Largest RCS (m^2) of ``rcs_model(aspect_rad, roll_rad)`` over aspect 0..180 deg and roll
    -max..+max, sampled every ``step_deg`` (the ends always included)."""
    aspect = np.deg2rad(np.linspace(0.0, 180.0, int(np.ceil(180.0 / step_deg)) + 1))
    n_roll = max(int(np.ceil(2.0 * np.rad2deg(max_roll_rad) / step_deg)) + 1, 2)
    roll = np.linspace(-max_roll_rad, max_roll_rad, n_roll)
    a, r = np.meshgrid(aspect, roll, indexing="ij")
    return float(np.max(rcs_model(a, r)))


def detection_radius_for(scenario, p_d: float = 0.5,
                         rcs_m2: float | None = None) -> Callable[[object], float]:
    """``radius_m_for(threat)`` for :func:`~stealth_onboard.mission.items.threat_fence_items`.

    The radius (m) is the detection range of eq. 8 for ``scenario.scans`` scans at probability
    ``p_d``, for ``rcs_m2`` (m^2; default: :func:`worst_case_rcs_m2` of the scenario's RCS model
    within its roll limit) and the threat's own ``c1``, ``c2``.
    """
    if not 0.0 < p_d < 1.0:
        raise ValueError(f"p_d must be in (0, 1), got {p_d!r}")
    sigma = (worst_case_rcs_m2(scenario.rcs, scenario.limits.max_roll_rad)
             if rcs_m2 is None else float(rcs_m2))
    scans = scenario.scans

    def radius_m_for(threat) -> float:
        return float(detection_range_m(sigma, threat.c1, threat.c2, scans=scans, p_d=p_d))

    return radius_m_for
