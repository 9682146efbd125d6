"""What the improved A*'s look-ahead returns and its eq. 3/5 waypoint check, shared by the
numpy look-ahead (planning/improved_astar.py, the reference) and the compiled one
(planning/_search_kernel.py), which improved_astar imports: here, neither imports the other."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..physics.kinematics import wrap_pi
from ..physics.turns import turn_fits


@dataclass
class Lookahead:
    first: int | None  # chosen control index, _GOAL, or None when nothing is feasible
    min_total: float  # min over sequences of J + h(leaf)
    child_pos: np.ndarray  # (b, 3) the root's children
    child_course: np.ndarray
    child_leg: np.ndarray
    child_flown: np.ndarray  # (b,) course the vehicle arrives on (differs after a start turn)
    child_ok: np.ndarray  # (b,) feasible first steps with a feasible continuation
    child_backed: np.ndarray  # (b,) min over continuations of (J - first edge + h(leaf))
    edges: int
    peak: float = 0.0  # the chosen sequence's largest edge p_max
    best_f: float = math.inf  # the chosen sequence's f (eq. 20 with the peak terms)


def turn_ok(turn_planned, turn_flown, leg_in, leg_out, r_min, phi_max) -> np.ndarray:
    """Eq. 3 and 5 at a waypoint: the course change within phi_max and the turn's lead
    r_min tan(turn / 2) within half of each leg beside it -- for the planned turn (between
    the lattice's chord courses) and for the turn flown from the course the vehicle arrives
    on (what ``sample_route`` flies and ``check_route`` judges after a start turn: the arc
    ends short of the chord's course, so a planned 60 deg turn at the next waypoint was a
    61.6 deg one, flown)."""
    tp = np.abs(wrap_pi(turn_planned))
    tf = np.abs(wrap_pi(turn_flown))
    return ((np.maximum(tp, tf) <= phi_max) & turn_fits(r_min, tp, leg_in, leg_out)
            & turn_fits(r_min, tf, leg_in, leg_out))
