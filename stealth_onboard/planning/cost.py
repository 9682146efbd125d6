"""The one cost model every planner uses: eq. 18 of the paper, per step (edge) of a route.

For a step of flown (3D) length L (km) from p0 to p1, entered on course ``course_in``:

    c = w_len L                                              (path length)
      + (L / l_ref) [ B1 |b1(p1)|^2                          (eq. 18-19: distance to the goal)
                      + epsilon mean P_Net                   (eq. 18: threat, eq. 12)
                      + kappa max(0, max P_Net - P_c) ]      (soft safe-penetration limit)
      + delta u^2                                            (eq. 18: control effort)

P_Net is evaluated at samples along the step *at the attitude flown there*: the turn onto the
step at p0 -- the arc of radius r_min that starts r_min tan(turn / 2) before p0 on the incoming
course and ends as far after it, banked at the roll limit with the course turning -- and then
the straight part, level on the step's course. So turning and banking change the RCS the
radars see (eq. 6). The arc's first half overlaps the end of the previous step, which was
priced level (that step did not know the next turn): the overlap is counted twice, which errs
on the side of caution. u = v^2 |turn| / L is the mean normal acceleration of the step
(eq. 1: phi' = u / v). The (L / l_ref) factors make the sum independent of how a route is cut
into steps; l_ref is the paper's l_min. The choices behind this form are in docs/planners.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..physics.kinematics import STRAIGHT_ON_RAD, wrap_pi

if TYPE_CHECKING:
    from .problem import PlanningProblem


@dataclass(frozen=True, slots=True)
class CostWeights:
    length: float = 1.0  # w_len, per km of path
    goal_distance: float = 0.0  # B1, per km^2 of |b1|^2, per l_ref km of path
    threat: float = 20.0  # epsilon, per unit of mean P_Net, per l_ref km of path
    peak: float = 400.0  # kappa, per unit of P_Net above p_limit, per l_ref km of path
    p_limit: float = 0.4  # P_c used by the soft limit (the paper's high-detection level)
    control: float = 0.002  # delta, per (m/s^2)^2 of mean normal acceleration, per step
    l_ref_km: float = 3.0  # the paper's l_min
    samples_per_km: float = 3.0  # P_Net samples along a step (at least 3 per step)


@dataclass
class EdgeCosts:
    cost: np.ndarray
    length_km: np.ndarray
    turn_rad: np.ndarray  # signed: positive is a left (counter-clockwise) turn
    p_mean: np.ndarray
    p_max: np.ndarray


TURN_SAMPLES = 4
"""P_Net samples on the turn at the start of each edge (both halves of the arc)."""


class CostModel:
    """Vectorised eq. 18 over many edges of one :class:`PlanningProblem`."""

    def __init__(self, problem):
        self.problem = problem
        self.w = problem.weights
        lim = problem.limits
        self.speed = lim.speed_m_s
        self.r_min_km = lim.min_turn_radius_km
        self.bank = lim.max_roll_rad
        self.evaluated = 0  # edges evaluated so far (a statistic)

    def samples_for(self, length_km: float) -> int:
        return max(3, int(np.ceil(length_km * self.w.samples_per_km)))

    def edges(self, p0, p1, course_in, n_samples: int | None = None) -> EdgeCosts:
        """Costs of E edges: ``p0``/``p1`` (E, 3) km, ``course_in`` (E,) rad.

        Each edge is priced on ``TURN_SAMPLES`` points of the turn at ``p0`` -- both halves:
        the last r_min tan(turn / 2) of the incoming course and the first of the new one,
        banked at the roll limit with the course turning -- and ``n_samples`` points of the
        straight part after it (default: ``samples_per_km`` over l_ref, the same for every
        edge, so an edge's cost never depends on the other edges priced with it).
        """
        p0 = np.asarray(p0, dtype=float).reshape(-1, 3)
        p1 = np.asarray(p1, dtype=float).reshape(-1, 3)
        e = len(p0)
        d = p1 - p0
        horiz = np.hypot(d[:, 0], d[:, 1])
        length = np.linalg.norm(d, axis=1)  # flown (3D) length
        leg_course = np.arctan2(d[:, 1], d[:, 0])
        c_in = np.broadcast_to(np.asarray(course_in, dtype=float).reshape(-1), (e,))
        turn = np.where(horiz > 1e-9, wrap_pi(leg_course - c_in), 0.0)
        turn = np.where(np.abs(turn) < STRAIGHT_ON_RAD, 0.0, turn)  # flown straight on
        lead = np.minimum(self.r_min_km * np.tan(np.abs(turn) / 2.0), horiz)
        with np.errstate(invalid="ignore", divide="ignore"):
            unit = np.where(horiz[:, None] > 1e-9, d / horiz[:, None], 0.0)  # per horizontal km
        # the straight part, after the turn
        k = n_samples or self.samples_for(self.w.l_ref_km)
        f = (np.arange(k) + 0.5) / k
        along = lead[:, None] + (horiz - lead)[:, None] * f[None, :]  # (E, k) km
        pts_s = p0[:, None, :] + unit[:, None, :] * along[:, :, None]
        course_s = np.broadcast_to(leg_course[:, None], (e, k))
        # the turn at p0, both halves (positions along the two tangent lines)
        g = (np.arange(TURN_SAMPLES) + 0.5) / TURN_SAMPLES
        before = (g < 0.5)[None, :, None]
        u_in = np.column_stack([np.cos(c_in), np.sin(c_in), np.zeros(e)])
        back = p0[:, None, :] - u_in[:, None, :] * (lead[:, None] * (1.0 - 2.0 * g))[:, :, None]
        ahead = p0[:, None, :] + unit[:, None, :] * (lead[:, None] * (2.0 * g - 1.0))[:, :, None]
        pts_t = np.where(before, back, ahead)
        course_t = c_in[:, None] + turn[:, None] * g[None, :]
        roll_t = np.broadcast_to((-np.sign(turn) * self.bank)[:, None], (e, TURN_SAMPLES))
        pts = np.concatenate([pts_t, pts_s], axis=1).reshape(-1, 3)
        course = np.concatenate([course_t, course_s], axis=1).reshape(-1)
        roll = np.concatenate([roll_t, np.zeros((e, k))], axis=1).reshape(-1)
        p = self.problem.p_net(pts, course, roll).reshape(e, TURN_SAMPLES + k)
        p_turn, p_straight = p[:, :TURN_SAMPLES], p[:, TURN_SAMPLES:]
        arc_len = self.r_min_km * np.abs(turn)
        straight_len = horiz - lead
        total = arc_len + straight_len
        with np.errstate(invalid="ignore", divide="ignore"):
            p_mean = np.where(total > 1e-12, (p_turn.mean(axis=1) * arc_len
                                              + p_straight.mean(axis=1) * straight_len) / total,
                              p_straight.mean(axis=1))
        p_max = np.where(np.abs(turn) > 1e-9, np.maximum(p_turn.max(axis=1), p_straight.max(
            axis=1)), p_straight.max(axis=1))
        w = self.w
        steps = length / w.l_ref_km
        b1 = np.sum((p1 - self.problem.goal_km) ** 2, axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where(horiz > 1e-9, self.speed**2 * np.abs(turn) / (horiz * 1000.0), 0.0)
        cost = (w.length * length
                + steps * (w.goal_distance * b1 + w.threat * p_mean
                           + w.peak * np.maximum(p_max - w.p_limit, 0.0))
                + w.control * u * u)
        self.evaluated += e
        return EdgeCosts(cost, length, turn, p_mean, p_max)

    def heuristic(self, xyz_km, max_step_km: float | None = None) -> np.ndarray:
        """An admissible estimate of the cost to the goal: the length term over the straight
        distance, plus the goal-distance term's lower bound for steps of at most
        ``max_step_km`` (B1 (d - L)^3 / (3 l_ref)). Threat terms are >= 0 and left out."""
        p = np.asarray(xyz_km, dtype=float).reshape(-1, 3)
        dist = np.maximum(np.linalg.norm(p - self.problem.goal_km, axis=1)
                          - self.problem.goal_radius_km, 0.0)
        h = self.w.length * dist
        if self.w.goal_distance > 0:
            step = self.w.l_ref_km if max_step_km is None else max_step_km
            h = h + self.w.goal_distance * np.maximum(dist - step, 0.0) ** 3 / (3 * self.w.l_ref_km)
        return h


def route_cost(problem, waypoints_km) -> float:
    """eq. 18 summed over a waypoint route from the problem's start course."""
    wp = np.asarray(waypoints_km, dtype=float).reshape(-1, 3)
    if len(wp) < 2:
        return 0.0
    model = CostModel(problem)
    d = np.diff(wp, axis=0)
    courses = np.arctan2(d[:, 1], d[:, 0])
    course_in = np.concatenate([[problem.start_course_rad], courses[:-1]])
    total = 0.0
    for i in range(len(d)):  # one edge at a time: each with its own sample count
        total += float(model.edges(wp[i:i + 1], wp[i + 1:i + 2], course_in[i:i + 1]).cost[0])
    return total


def route_peak_p_net(problem: PlanningProblem, waypoints_km, samples_per_km: float = 10.0
                     ) -> float:
    """Highest P_net (eq. 12) of the problem's picture along a waypoint route, flown from
    ``problem.start_course_rad`` (turns at the bank limit, then level), 0 for < 2 points."""
    wp = np.asarray(waypoints_km, dtype=float).reshape(-1, 3)
    if len(wp) < 2 or len(problem.net) == 0:
        return 0.0
    model = CostModel(problem)
    d = np.diff(wp, axis=0)
    courses = np.arctan2(d[:, 1], d[:, 0])
    course_in = np.concatenate([[problem.start_course_rad], courses[:-1]])
    peak = 0.0
    for i in range(len(d)):
        length = float(np.hypot(d[i, 0], d[i, 1]))
        n = max(3, math.ceil(length * samples_per_km))
        e = model.edges(wp[i:i + 1], wp[i + 1:i + 2], course_in[i:i + 1], n_samples=n)
        peak = max(peak, float(e.p_max[0]))
    return peak


def route_attitudes(waypoints_km, start_course_rad: float, limits):
    """Course and pitch of the leg leaving each waypoint, and the bank of its turn."""
    wp = np.asarray(waypoints_km, dtype=float).reshape(-1, 3)
    if len(wp) < 2:
        z = np.zeros(len(wp))
        return z + start_course_rad, z, z
    d = np.diff(wp, axis=0)
    course = np.arctan2(d[:, 1], d[:, 0])
    pitch = np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1]))
    course = np.concatenate([course, course[-1:]])
    pitch = np.concatenate([pitch, pitch[-1:]])
    prev = np.concatenate([[start_course_rad], course[:-1]])
    turn = wrap_pi(course - prev)
    roll = np.where(np.abs(turn) >= STRAIGHT_ON_RAD, -np.sign(turn) * limits.max_roll_rad, 0.0)
    return course, pitch, roll
