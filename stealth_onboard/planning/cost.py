"""The one cost model every planner uses: eq. 18 of the paper, per step (edge) of a route.

For a step of flown (3D) length L (km) from p0 to p1, entered on course ``course_in``:

    c = w_len L                                              (path length)
      + (L / l_ref) [ B1 |b1(p1)|^2                          (eq. 18-19: distance to the goal)
                      + epsilon mean P_Net                   (eq. 18: threat, eq. 12)
                      + kappa max(0, max P_Net - P_c) ]      (soft safe-penetration limit)
      + delta u^2                                            (eq. 18: control effort)

P_Net is evaluated at samples along the step *at the attitude flown there*: the turn onto the
step at p0 -- points on the arc of radius r_min that starts r_min tan(turn / 2) before p0 on
the incoming course and ends as far after it, banked at the roll limit with the course
turning -- and then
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

from ..physics import kernel
from ..physics.kinematics import wrap_pi
from ..physics.trajectory import sample_route
from ..physics.turns import (
    STRAIGHT_ON_RAD,
    arc_length_km,
    lead_km,
    radius_for_lead_km,
    start_arc,
)
from . import _cost_kernel

if TYPE_CHECKING:
    from .problem import PlanningProblem


@dataclass
class EdgeCosts:
    cost: np.ndarray
    length_km: np.ndarray
    turn_rad: np.ndarray  # signed: positive is a left (counter-clockwise) turn
    p_mean: np.ndarray
    p_max: np.ndarray


TURN_SAMPLES = 4
"""P_Net samples on the turn at the start of each edge (both halves of the arc)."""

START_ARC_SAMPLES = 6
"""P_Net samples on the start turn's arc (:meth:`CostModel.start_edges`)."""


@dataclass
class StartEdgeCosts:
    cost: np.ndarray
    p_max: np.ndarray
    course_out: np.ndarray  # the course the vehicle arrives at p1 on (tangent point -> p1)


class CostModel:
    """Vectorised eq. 18 over many edges of one :class:`PlanningProblem`."""

    def __init__(self, problem, backend: str | None = None):
        """``backend``: "numba" prices edges with the compiled geometry (planning/
        _cost_kernel.py), "numpy" with the reference code below; None: the detection
        kernel's default (:func:`..physics.kernel.backend`)."""
        self.problem = problem
        self.compiled = kernel.backend(backend) == "numba"
        self.w = problem.weights
        lim = problem.limits
        self.speed = lim.speed_m_s
        self.r_min_km = lim.min_turn_radius_km
        self.bank = lim.max_roll_rad
        self.evaluated = 0  # edges evaluated so far (a statistic)
        self._goal = np.ascontiguousarray(problem.goal_km, dtype=float)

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
        if self.compiled:
            return self._edges_compiled(p0, p1, course_in, n_samples)
        return self.edges_numpy(p0, p1, course_in, n_samples)

    def _edges_compiled(self, p0, p1, course_in, n_samples) -> EdgeCosts:
        """:meth:`edges_numpy`'s formulas in two compiled loops around one P_Net call."""
        p0 = np.ascontiguousarray(p0, dtype=float).reshape(-1, 3)
        p1 = np.ascontiguousarray(p1, dtype=float).reshape(-1, 3)
        e = len(p0)
        c_in = np.ascontiguousarray(np.broadcast_to(
            np.asarray(course_in, dtype=float).reshape(-1), (e,)))
        k = n_samples or self.samples_for(self.w.l_ref_km)
        s = TURN_SAMPLES + k
        pts, crs, rll = np.empty((e * s, 3)), np.empty(e * s), np.empty(e * s)
        geo = np.empty((e, 5))
        _cost_kernel.edge_samples(p0, p1, c_in, float(self.r_min_km), float(self.bank), int(k),
                                  TURN_SAMPLES, pts, crs, rll, geo)
        p = self.problem.p_net(pts, crs, rll).reshape(e, s)
        w = self.w
        cost, p_mean, p_max = np.empty(e), np.empty(e), np.empty(e)
        _cost_kernel.edge_reduce(p, geo, p1, self._goal, TURN_SAMPLES, float(w.length),
                                 float(w.goal_distance), float(w.threat), float(w.peak),
                                 float(w.p_limit), float(w.control), float(w.l_ref_km),
                                 float(self.speed), cost, p_mean, p_max)
        self.evaluated += e
        return EdgeCosts(cost, geo[:, 0].copy(), geo[:, 2].copy(), p_mean, p_max)

    def edges_numpy(self, p0, p1, course_in, n_samples: int | None = None) -> EdgeCosts:
        """:meth:`edges` in numpy: the reference the compiled path is tested against."""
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
        lead = np.minimum(lead_km(self.r_min_km, turn), horiz)
        with np.errstate(invalid="ignore", divide="ignore"):
            unit = np.where(horiz[:, None] > 1e-9, d / horiz[:, None], 0.0)  # per horizontal km
        # the straight part, after the turn
        k = n_samples or self.samples_for(self.w.l_ref_km)
        f = (np.arange(k) + 0.5) / k
        along = lead[:, None] + (horiz - lead)[:, None] * f[None, :]  # (E, k) km
        pts_s = p0[:, None, :] + unit[:, None, :] * along[:, :, None]
        course_s = np.broadcast_to(leg_course[:, None], (e, k))
        # the turn at p0, both halves, on its arc: tangent to the incoming course ``lead``
        # before p0 and to the step ``lead`` after it (as trajectory.sample_route flies it)
        g = np.linspace(0.0, 1.0, TURN_SAMPLES + 1)[1:]  # to the arc end, banked there
        half = np.abs(turn) / 2.0
        radius = np.where(half > 0, radius_for_lead_km(lead, turn), 0.0)
        u_in = np.column_stack([np.cos(c_in), np.sin(c_in)])
        left_of_in = np.column_stack([-u_in[:, 1], u_in[:, 0]])
        centre = (p0[:, :2] - u_in * lead[:, None]
                  + left_of_in * (np.sign(turn) * radius)[:, None])
        ang = (np.arctan2(-left_of_in[:, 1] * np.sign(turn), -left_of_in[:, 0] * np.sign(turn))
               [:, None] + turn[:, None] * g[None, :])
        pts_t = np.empty((e, TURN_SAMPLES, 3))
        pts_t[:, :, 0] = centre[:, :1] + radius[:, None] * np.cos(ang)
        pts_t[:, :, 1] = centre[:, 1:] + radius[:, None] * np.sin(ang)
        # altitude: held before p0, along the step after it
        climb = np.where(horiz > 1e-9, d[:, 2] / np.where(horiz > 1e-9, horiz, 1.0), 0.0)
        pts_t[:, :, 2] = p0[:, 2:3] + (climb * lead)[:, None] * np.maximum(2.0 * g - 1.0, 0.0)
        straight_on = half <= 0
        pts_t[straight_on] = p0[straight_on, None, :]
        course_t = c_in[:, None] + turn[:, None] * g[None, :]
        roll_t = np.broadcast_to((-np.sign(turn) * self.bank)[:, None], (e, TURN_SAMPLES))
        pts = np.concatenate([pts_t, pts_s], axis=1).reshape(-1, 3)
        course = np.concatenate([course_t, course_s], axis=1).reshape(-1)
        roll = np.concatenate([roll_t, np.zeros((e, k))], axis=1).reshape(-1)
        p = self.problem.p_net(pts, course, roll).reshape(e, TURN_SAMPLES + k)
        p_turn, p_straight = p[:, :TURN_SAMPLES], p[:, TURN_SAMPLES:]
        arc_len = arc_length_km(self.r_min_km, turn)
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

    def start_edges(self, p0, course0: float, p1, courses=None, n_samples: int | None = None
                    ) -> StartEdgeCosts:
        """eq. 18 of first steps from the start state (``p0`` (3,) on ``course0``) to each of
        ``p1`` (E, 3), as ``sample_route`` flies them: an arc from p0 banked at the roll limit
        to the tangent point T (:func:`start_arc`), priced on ``START_ARC_SAMPLES`` points
        with the eq. 18 terms per km of arc, then the straight T -> p1 priced by
        :meth:`edges` (no turn: it starts on the arc's final course). The control term uses
        the whole step's mean normal acceleration, as :meth:`edges` does. (:meth:`edges`
        prices a waypoint's turn, half of it before p0, which a vehicle taking over a new
        route at p0 never flies.) ``courses``: the steps' courses (default: towards p1)."""
        prob, w, lim = self.problem, self.w, self.problem.limits
        r = lim.min_turn_radius_km
        p0 = np.asarray(p0, dtype=float).reshape(3)
        p1 = np.asarray(p1, dtype=float).reshape(-1, 3)
        if courses is None:
            courses = np.arctan2(p1[:, 1] - p0[1], p1[:, 0] - p0[0])
        L = np.hypot(p1[:, 0] - p0[0], p1[:, 1] - p0[1])
        s, c_t, cx, cy, a0, sweep = start_arc(p0, course0, courses, L, r, geometry=True)
        f = np.linspace(0.0, 1.0, START_ARC_SAMPLES + 1)[1:]  # to the arc end, banked there
        ang = a0[:, None] + sweep[:, None] * f[None, :]
        e = len(p1)
        pts = np.stack([p0[0] + cx[:, None] + r * np.cos(ang), p0[1] + cy[:, None]
                        + r * np.sin(ang), np.full((e, START_ARC_SAMPLES), p0[2])], axis=-1)
        roll = np.broadcast_to((-np.sign(sweep) * lim.max_roll_rad)[:, None], ang.shape)
        crs = course0 + sweep[:, None] * f[None, :]
        arc = np.abs(sweep) > 1e-9
        p_arc = np.zeros((e, START_ARC_SAMPLES))
        if arc.any():
            p_arc[arc] = prob.p_net(pts[arc].reshape(-1, 3), crs[arc].reshape(-1),
                                    roll[arc].reshape(-1)).reshape(-1, START_ARC_SAMPLES)
        t_pos = np.column_stack([p0[0] + np.where(arc, p1[:, 0] - p0[0] - s * np.cos(c_t), 0.0),
                                 p0[1] + np.where(arc, p1[:, 1] - p0[1] - s * np.sin(c_t), 0.0),
                                 np.full(e, p0[2])])
        n = self.samples_for(float(L.max(initial=0.0))) if n_samples is None else n_samples
        st = self.edges(t_pos, p1, c_t, n_samples=n)
        arc_len = arc_length_km(r, sweep)
        arc_cost = (w.length * arc_len + (arc_len / w.l_ref_km)
                    * (w.threat * p_arc.mean(axis=1)
                       + w.peak * np.maximum(p_arc.max(axis=1) - w.p_limit, 0.0)))
        total = arc_len + st.length_km
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where(total > 1e-9, lim.speed_m_s**2 * np.abs(sweep) / (total * 1000.0), 0.0)
        cost = st.cost + arc_cost + w.control * u * u
        p_max = np.where(arc, np.maximum(st.p_max, p_arc.max(axis=1)), st.p_max)
        return StartEdgeCosts(cost, p_max, c_t)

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
    """eq. 18 summed over a waypoint route as it is flown from the problem's start state: the
    first step with the start turn (:meth:`CostModel.start_edges`), each later one with the
    turn at its first waypoint from the course the vehicle arrives there on, each sampled
    ``samples_per_km`` over its own length. The edges' default, over l_ref, gave every leg 9
    samples: on a 22.6 km leg across scenario 2 they found a peak of 0.53 where the leg
    reaches 0.83, and priced it at 439 instead of 1345."""
    wp = np.asarray(waypoints_km, dtype=float).reshape(-1, 3)
    if len(wp) < 2:
        return 0.0
    model = CostModel(problem)
    first = model.start_edges(wp[0], problem.start_course_rad, wp[1:2])
    total = float(first.cost[0])
    if len(wp) < 3:
        return total
    # the later edges priced in one call per sample count (an edge's cost does not depend on
    # the others priced with it), summed in route order
    d = np.diff(wp[1:], axis=0)
    legs = np.arctan2(d[:, 1], d[:, 0])
    course_in = np.concatenate([first.course_out[:1], legs[:-1]])
    n = np.array([model.samples_for(math.hypot(x, y)) for x, y in d[:, :2]])
    cost = np.empty(len(d))
    for k in np.unique(n):
        i = np.flatnonzero(n == k)
        cost[i] = model.edges(wp[1:-1][i], wp[2:][i], course_in[i], n_samples=int(k)).cost
    for c in cost:
        total += float(c)
    return total


def route_peak_p_net(problem: PlanningProblem, waypoints_km, samples_per_km: float = 10.0,
                     flown_km: float = 0.0) -> float:
    """Highest P_net of the problem's picture, as planners price it (``problem.p_net``: eq.
    12 plus the weights' pop-up margin), along the track flown on a waypoint route from
    ``problem.start_course_rad``: :func:`~..physics.trajectory.sample_route`'s
    track (the start turn, then straight legs joined by arcs at the bank limit, each sample at
    its course and roll), every ``1 / samples_per_km`` km at most; 0 for < 2 points.
    ``flown_km``: the first so many km of the track are behind the vehicle and not counted
    (a route judged from the start of the leg being flown, so that the turn at that leg's end
    has the lead the autopilot gives it).

    With ``popup_margin`` 0 this is the peak P_h measures on a flown track (P_h itself is
    always eq. 12); either way it is not the cost model's per-edge estimate:
    the cost model prices a turn on a few points at its corner, which can miss the arc's peak
    by a few hundredths, and an optimiser finds such misses (planning/refine.py)."""
    wp = np.asarray(waypoints_km, dtype=float).reshape(-1, 3)
    if len(wp) < 2 or len(problem.net) == 0:
        return 0.0
    track = sample_route(wp, problem.limits, spacing_km=1.0 / samples_per_km,
                         start_course_rad=problem.start_course_rad)
    ahead = track.s_km >= flown_km - 1e-9
    if not ahead.any():
        return 0.0
    return float(np.max(problem.p_net(track.xyz_km[ahead], track.course_rad[ahead],
                                      track.roll_rad[ahead])))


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
