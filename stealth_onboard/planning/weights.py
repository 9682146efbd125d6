"""The weights of the edge cost (eq. 18) and the one route trade-off: what a km of path, a unit
of P_Net and a unit of peak above P_c are worth against each other. Their own module, so that
the problem (which carries them) and the cost model (which uses them) both import it and not
each other."""

from __future__ import annotations

from dataclasses import dataclass

from ..physics.detection import HIGH_DETECTION


@dataclass(frozen=True, slots=True)
class CostWeights:
    length: float = 1.0  # w_len, per km of path
    goal_distance: float = 0.0  # B1, per km^2 of |b1|^2, per l_ref km of path
    threat: float = 20.0  # epsilon, per unit of mean P_Net, per l_ref km of path
    peak: float = 400.0  # kappa, per unit of P_Net above p_limit, per l_ref km of path
    p_limit: float = HIGH_DETECTION  # P_c used by the soft limit (physics.detection)
    control: float = 0.002  # delta, per (m/s^2)^2 of mean normal acceleration, per step
    l_ref_km: float = 3.0  # the paper's l_min
    samples_per_km: float = 3.0  # P_Net samples along a step (at least 3 per step)
    # the route trade-off, not part of eq. 18: cost units (km of path) per unit of a route's
    # peak P_Net wherever routes are compared (the improved A*'s choice, the route refinement,
    # the daemon's "no worse"); 20: a peak 0.05 lower is worth 1 km more of path
    peak_rate: float = 20.0
    # the pop-up margin, a probability: planners price P_Net as eq. 12 with one more radar
    # that detects with this probability wherever the vehicle is (K0 held), i.e. P_Net +
    # popup_margin x P(exactly K0 - 1 known radars detect), so a route one radar short of
    # detection costs more than one far from it; 0: eq. 12 itself (docs/planners.md). It
    # lifts no P_Net above p_limit - popup_margin_below: the soft limit's band (from P_c -
    # the improved A*'s peak_margin 0.1) and kappa stay eq. 12's
    popup_margin: float = 0.2
    popup_margin_below: float = 0.1

    @property
    def popup_margin_cap(self) -> float:
        """The P_Net the pop-up margin lifts no value above."""
        return max(self.p_limit - self.popup_margin_below, 0.0)
