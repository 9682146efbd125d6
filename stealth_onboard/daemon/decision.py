"""Whether a freshly planned route should replace the mission being flown.

:func:`decide` is the decision: a pure function of the :class:`Situation` (the candidate, the
problem it answers, the flown mission) and a :class:`DecisionMemory` (one frozen value),
returning an :class:`Action` (upload, keep, hold, wait) and the memory after it. Uploading in
flight is not free (not atomic on ArduPilot; each swap banks the vehicle), so a candidate
replaces the flown mission only when it is valid and there is a reason (:func:`assess`):

1. it is **complete** (PlannerStatus EXACT), finite, starts at the vehicle and ends within
   the goal radius;
2. it passes :func:`~stealth_onboard.physics.limits.check_route` (eq. 3-5, from the vehicle's
   course) and stays in the region;
3. and there is no flown mission; or the flown mission is **unsafe** (peak P_net, eq. 12,
   above ``unsafe_p_net``) and the candidate's peak is ``unsafe_min_gain`` lower; or the
   candidate is **clearly safer** (peak ``min_peak_gain`` lower), or **clearly better** (cost,
   eq. 18, ``min_improvement`` lower, at no higher peak and not unsafe); or, with
   ``adopt_new_picture``, the flown mission was chosen without the candidate's threat picture
   and the candidate is **no worse** (peak, and cost + ``peak_rate`` x peak, no higher; the
   problem's ``CostWeights.peak_rate``, the route trade-off the planners use too) and
   differs from it by more than ``on_route_km``: once per picture;
4. or, with ``answer_new_threats``, radars the flown mission was not chosen with (a pop-up)
   while it is safe and rules 1-3 keep it: the candidate if no worse, else the flown route
   from the vehicle on (:attr:`Assessment.route_km`, checked as in 2), once per new radar
   set. An unsafe flown mission is never re-sent.

Then, with the memory: **hysteresis** (:func:`held`) for the picture the flown mission was
chosen for, which a swap must beat by the figures it was accepted with; **waiting**
(:func:`waits_for_search`) once per picture for an unsafe answer to an unfinished search;
**settling** (``settle_s`` vehicle seconds after a swap, until the vehicle joins one of the
new legs or a new picture comes) judges the mission by its accepted figures, for safety only:
they include the stretch flown since, so any candidate from further on would look better.

Both routes are judged under the same picture from the vehicle's state. The flown mission is
judged as the vehicle flies it: on its leg (within ``on_route_km``, course within 10 deg),
from the foot point at the leg's course, its peak sampled from the leg's start
(:meth:`_Flown.peak_p_net`); otherwise from the vehicle with its turn onto the remaining
waypoints. P_net is sampled ``samples_per_km`` per km at the attitude flown. No I/O.
The flights behind each rule: docs/operations.md, "Why these rules".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from enum import Enum
from typing import NamedTuple

import numpy as np

from ..physics.limits import check_route
from ..physics.trajectory import distance_to_polyline_km, feet_on_segments, resample_polyline
from ..planning.cost import route_cost, route_peak_p_net
from ..planning.problem import PlanningProblem
from ..planning.result import PlanResult
from .config import DecisionConfig

__all__ = ["KEPT_OUT", "Accepted", "Act", "Action", "Assessment", "DecisionMemory", "Reason",
           "Situation", "assess", "decide", "held", "route_deviation_km", "route_peak_p_net",
           "should_upload", "unsafe_unanswered", "waits_for_search"]

_SAME_POINT_KM = 1e-3  # 1 m: the flown mission already starts at the vehicle


class Reason(Enum):
    # upload
    NO_CURRENT_MISSION = "no_current_mission"
    CURRENT_UNSAFE = "current_unsafe"
    CLEARLY_SAFER = "clearly_safer"
    CLEARLY_BETTER = "clearly_better"
    NEW_PICTURE = "new_picture"
    NEW_THREATS = "new_threats"  # the candidate, as the answer to new radars
    NEW_THREATS_FLOWN = "new_threats_flown"  # the flown route again, as that answer
    # keep the flown mission
    NOT_COMPLETE = "candidate_not_complete"
    BAD_ROUTE = "candidate_bad_route"  # too short, not finite, not from the vehicle
    NOT_AT_GOAL = "candidate_not_at_goal"
    LIMITS = "candidate_breaks_limits"  # eq. 3-5 or the region
    CANDIDATE_UNSAFE = "candidate_unsafe"
    NOT_SAFER = "candidate_not_safer"
    RISKIER = "candidate_riskier"
    NOT_BETTER_ENOUGH = "candidate_not_better_enough"


@dataclass(frozen=True)
class Assessment:
    """The decision with its figures (NaN where not computed)."""

    upload: bool
    reason: Reason
    detail: str = ""
    current_peak_p_net: float = math.nan
    candidate_peak_p_net: float = math.nan
    current_cost: float = math.nan
    candidate_cost: float = math.nan
    # what to upload when it is not the candidate: the flown route from the vehicle on
    route_km: np.ndarray | None = field(default=None, compare=False)

    @property
    def uploaded_peak_p_net(self) -> float:
        """The peak P_net of what is uploaded (the candidate's, or the flown route's)."""
        return self.candidate_peak_p_net if self.route_km is None else self.current_peak_p_net

    @property
    def uploaded_cost(self) -> float:
        return self.candidate_cost if self.route_km is None else self.current_cost


_ON_LEG_DEG = 10.0  # the vehicle's course within this of the leg's: it is flying that leg


def route_deviation_km(a_km, b_km, spacing_km: float = 0.1) -> float:
    """How far apart two routes get (km, horizontal): the larger of the two one-sided
    distances from points every ``spacing_km`` along one polyline to the other polyline."""
    return max(_one_sided_km(a_km, b_km, spacing_km), _one_sided_km(b_km, a_km, spacing_km))


def _one_sided_km(a_km, b_km, spacing_km: float) -> float:
    a = np.asarray(a_km, dtype=float).reshape(-1, 3)
    b = np.asarray(b_km, dtype=float).reshape(-1, 3)[:, :2]
    if len(a) == 0 or len(b) == 0:
        return 0.0
    return float(np.max(distance_to_polyline_km(resample_polyline(a, spacing_km), b)))


class _Flown(NamedTuple):
    """The flown mission as :func:`_from_vehicle` judges it."""

    problem: PlanningProblem  # the state it is judged from: the foot point, or the vehicle
    route: np.ndarray  # the waypoints still to fly, from that state on
    leg_from_km: np.ndarray | None = None  # on a leg: where that leg began
    flown_km: float = 0.0  # on a leg: how far along it the foot point is (3D)

    @property
    def on_leg(self) -> bool:
        return self.leg_from_km is not None

    def peak_p_net(self, samples_per_km: float) -> float:
        """The route's peak P_net ahead of the judged state. On a leg it is sampled from the
        leg's start, without the stretch already flown, so the turn at the leg's end has the
        lead the autopilot gives it (r_min tan(theta / 2), at most half of the whole leg, not
        of what is left of it; sim/guidance.py)."""
        if not self.on_leg:
            return route_peak_p_net(self.problem, self.route, samples_per_km)
        start = self.problem.moved_to(self.leg_from_km, self.problem.start_course_rad)
        return route_peak_p_net(start, np.vstack([self.leg_from_km[None, :], self.route[1:]]),
                                samples_per_km, self.flown_km)


def _from_vehicle(problem: PlanningProblem, waypoints_km, leg_start_km=None,
                  on_route_km: float = 0.0) -> _Flown:
    """The flown mission's remaining waypoints as the vehicle will fly them, and the state
    to judge them from (see the module docstring).

    The vehicle's predicted position may lie on the leg to the current waypoint or, when the
    prediction runs past it, on a later leg: the nearest leg it is on (within ``on_route_km``,
    course within _ON_LEG_DEG) is the one it will be flying."""
    wp = np.asarray(waypoints_km, dtype=float).reshape(-1, 3)
    here = problem.start_km
    if len(wp) and np.linalg.norm(wp[0] - here) <= _SAME_POINT_KM:
        return _Flown(problem, wp)
    if leg_start_km is not None and len(wp) and on_route_km > 0.0:
        line = np.vstack([np.asarray(leg_start_km, dtype=float).reshape(1, 3), wp])
        u, foot2, off = (v[0] for v in feet_on_segments(here[None, :], line))
        leg = np.diff(line, axis=0)
        course = np.arctan2(leg[:, 1], leg[:, 0])
        turn = np.abs(np.remainder(problem.start_course_rad - course + np.pi, 2 * np.pi)
                      - np.pi)
        ok = ((np.sum(leg[:, :2] ** 2, axis=1) > 1e-12) & (u < 1.0) & (off <= on_route_km)
              & (np.degrees(turn) <= _ON_LEG_DEG)
              & (np.hypot(*(line[1:, :2] - foot2).T) > _SAME_POINT_KM))
        if ok.any():
            i = int(np.flatnonzero(ok)[np.argmin(off[ok])])
            foot = line[i] + u[i] * leg[i]
            return _Flown(problem.moved_to(foot, float(course[i])),
                          np.vstack([foot[None, :], line[i + 1:]]), line[i].copy(),
                          float(u[i] * np.linalg.norm(leg[i])))
    return _Flown(problem, np.vstack([here[None, :], wp]))


def assess(current_mission_km, candidate: PlanResult, problem: PlanningProblem,
           config: DecisionConfig | None = None, samples_per_km: float = 10.0,
           leg_start_km=None, new_picture: bool = False, new_threats: bool = False,
           settling: Accepted | None = None) -> Assessment:
    """The full decision (see the module docstring). ``current_mission_km``: the flown
    mission's remaining waypoints (N, 3) km, None or empty when nothing is flown;
    ``leg_start_km``: where the leg to its first one begins (None: unknown);
    ``new_picture``: the flown mission was not chosen for this threat picture;
    ``new_threats``: nor with all of its radars (rule 4);
    ``problem``: the problem of the current picture the candidate was planned for;
    ``settling``: the flown mission was uploaded moments ago for this picture, with these
    figures, and the vehicle may still be turning onto it: when it is not yet on one of its
    legs, the mission is judged by the figures it was accepted with, not from the vehicle."""
    cfg = config or DecisionConfig()
    if not candidate.complete:
        return Assessment(False, Reason.NOT_COMPLETE, f"status {candidate.status.value}")
    wp = np.asarray(candidate.waypoints_km, dtype=float)
    if wp.ndim != 2 or wp.shape[1] != 3 or len(wp) < 2 or not np.all(np.isfinite(wp)):
        return Assessment(False, Reason.BAD_ROUTE, f"waypoints of shape {wp.shape}")
    if np.linalg.norm(wp[0] - problem.start_km) > _SAME_POINT_KM:
        return Assessment(False, Reason.BAD_ROUTE, "does not start at the vehicle")
    if not problem.at_goal(wp[-1])[0]:
        return Assessment(False, Reason.NOT_AT_GOAL, f"ends at {wp[-1].round(3).tolist()} km")
    violations = check_route(wp, problem.limits, problem.region,
                             start_course_rad=problem.start_course_rad)
    if violations:
        more = f" (+{len(violations) - 1} more)" if len(violations) > 1 else ""
        return Assessment(False, Reason.LIMITS, violations[0].message + more)
    cand_peak = route_peak_p_net(problem, wp, samples_per_km)
    cand_cost = route_cost(problem, wp)
    current = (None if current_mission_km is None
               else np.asarray(current_mission_km, dtype=float).reshape(-1, 3))
    if current is None or len(current) == 0:
        return Assessment(True, Reason.NO_CURRENT_MISSION, "", math.nan, cand_peak, math.nan,
                          cand_cost)
    flown = _from_vehicle(problem, current, leg_start_km, cfg.on_route_km)
    cur = flown.route
    settled = settling is not None and not flown.on_leg  # not on a leg: still turning
    if settled:
        cur_peak, cur_cost = settling.peak_p_net, settling.cost
    else:
        cur_peak = flown.peak_p_net(samples_per_km)
        cur_cost = route_cost(flown.problem, cur)
    figures = dict(current_peak_p_net=cur_peak, candidate_peak_p_net=cand_peak,
                   current_cost=cur_cost, candidate_cost=cand_cost)
    if cur_peak > cfg.unsafe_p_net:
        if cand_peak < cur_peak - cfg.unsafe_min_gain:
            return Assessment(True, Reason.CURRENT_UNSAFE,
                              f"priced peak P_net {cur_peak:.3f} > {cfg.unsafe_p_net:g}, "
                              f"candidate {cand_peak:.3f}", **figures)
        return Assessment(False, Reason.NOT_SAFER,
                          f"priced peak P_net {cur_peak:.3f}, candidate {cand_peak:.3f}",
                          **figures)
    if settled:  # the accepted figures include what has been flown since: no comparison of
        # a candidate from further on against them but for safety (above)
        return Assessment(False, Reason.NOT_BETTER_ENOUGH,
                          "settling: the vehicle is still turning onto the mission uploaded "
                          "for this picture", **figures)
    a = _compare(wp, cur, figures, new_picture, cfg, problem.weights.peak_rate)
    if a.upload or not (new_threats and cfg.answer_new_threats) or a.reason not in _ANSWERABLE:
        return a
    return _answer_new_threats(a, current, problem, cfg)


_ANSWERABLE = (Reason.CANDIDATE_UNSAFE, Reason.NOT_BETTER_ENOUGH, Reason.RISKIER)


def _no_worse(a: Assessment, peak_rate: float) -> bool:
    """No higher peak, and no higher cost + ``peak_rate`` x peak, than the flown mission."""
    return (a.candidate_peak_p_net <= a.current_peak_p_net
            and a.candidate_cost + peak_rate * a.candidate_peak_p_net
            <= a.current_cost + peak_rate * a.current_peak_p_net)


def _answer_new_threats(a: Assessment, current, problem: PlanningProblem,
                        cfg: DecisionConfig) -> Assessment:
    """Rule 4: the answer to radars the flown mission was not chosen with, when rules 1-3
    kept it (``a``) while it is safe: the candidate when no worse, else the flown route from
    the vehicle on, if it passes the checks from here (else ``a``: kept)."""
    if a.reason is not Reason.CANDIDATE_UNSAFE and _no_worse(a, problem.weights.peak_rate):
        return replace(a, upload=True, reason=Reason.NEW_THREATS,
                       detail=f"planned with new radars, no worse (peak "
                              f"{a.candidate_peak_p_net:.3f} vs {a.current_peak_p_net:.3f})")
    route = _from_vehicle(problem, current).route
    if len(route) < 2 or check_route(route, problem.limits, problem.region,
                                     start_course_rad=problem.start_course_rad):
        return a
    return replace(a, upload=True, reason=Reason.NEW_THREATS_FLOWN, route_km=route,
                   detail=f"flown route kept for new radars ({a.reason.value}: peak "
                          f"{a.candidate_peak_p_net:.3f} vs flown {a.current_peak_p_net:.3f})")


def _compare(wp, cur, figures: dict, new_picture: bool, cfg: DecisionConfig,
             peak_rate: float) -> Assessment:
    """Rule 3 below the unsafe level: the candidate ``wp`` against the flown route ``cur``
    (both valid, the flown mission safe), by their ``figures``."""
    cand_peak, cur_peak = figures["candidate_peak_p_net"], figures["current_peak_p_net"]
    cand_cost, cur_cost = figures["candidate_cost"], figures["current_cost"]
    if cand_peak > cfg.unsafe_p_net:
        return Assessment(False, Reason.CANDIDATE_UNSAFE,
                          f"candidate peak P_net {cand_peak:.3f} > {cfg.unsafe_p_net:g}",
                          **figures)
    if cur_peak - cand_peak >= cfg.min_peak_gain:
        return Assessment(True, Reason.CLEARLY_SAFER,
                          f"peak P_net {cand_peak:.3f} < flown {cur_peak:.3f} by at least "
                          f"{cfg.min_peak_gain:g}", **figures)
    if cand_cost >= cur_cost * (1.0 - cfg.min_improvement):
        keep = Assessment(False, Reason.NOT_BETTER_ENOUGH,
                          f"cost {cand_cost:.3f} vs flown {cur_cost:.3f}", **figures)
        if (new_picture and cfg.adopt_new_picture and _no_worse(keep, peak_rate)
                and route_deviation_km(wp, cur) > cfg.on_route_km):
            return replace(keep, upload=True, reason=Reason.NEW_PICTURE,
                           detail=f"planned with the new picture, no worse (peak "
                                  f"{cand_peak:.3f} vs {cur_peak:.3f}, cost {cand_cost:.3f} "
                                  f"vs {cur_cost:.3f})")
        return keep
    if cand_peak > cur_peak:
        return Assessment(False, Reason.RISKIER,
                          f"cheaper but peak P_net {cand_peak:.3f} > flown {cur_peak:.3f}",
                          **figures)
    return Assessment(True, Reason.CLEARLY_BETTER,
                      f"cost {cand_cost:.3f} < {cur_cost:.3f} by more than "
                      f"{cfg.min_improvement:.0%}", **figures)


def unsafe_unanswered(a: Assessment, config: DecisionConfig | None = None) -> bool:
    """The flown mission was judged unsafe (peak P_net above ``unsafe_p_net``) and this
    candidate does not replace it: the daemon plans again at once instead of a cycle later,
    since every cycle flies the vehicle on along the unsafe route."""
    cfg = config or DecisionConfig()
    return (not a.upload) and a.current_peak_p_net > cfg.unsafe_p_net


def waits_for_search(a: Assessment, candidate: PlanResult,
                     config: DecisionConfig | None = None) -> bool:
    """Whether an upload :func:`assess` allowed waits for the planner's next answer: the
    candidate answers a search still under way and is unsafe itself (the caller waits once
    per picture, see the module docstring)."""
    cfg = config or DecisionConfig()
    return (cfg.wait_for_search and a.upload and candidate.interim
            and a.candidate_peak_p_net > cfg.unsafe_p_net)


def should_upload(current_mission_km, candidate: PlanResult, problem: PlanningProblem,
                  config: DecisionConfig | None = None) -> tuple[bool, Reason]:
    """``(upload, reason)``: :func:`assess` without the figures."""
    a = assess(current_mission_km, candidate, problem, config)
    return a.upload, a.reason


@dataclass(frozen=True)
class Accepted:
    """The flown mission as it was accepted: for which picture, with what peak and cost, and
    with which radars (rule 4 answers radars not among them)."""

    picture_id: int
    peak_p_net: float
    cost: float
    radar_ids: frozenset[str] = frozenset()


def held(a: Assessment, accepted: Accepted | None, picture_id: int,
         config: DecisionConfig | None = None) -> bool:
    """Whether an upload that :func:`assess` allowed is held back by hysteresis.

    Only for the picture the flown mission was chosen for (a new picture always allows the
    swap). That mission was the best answer then, with its risk and cost known; re-judged
    from a new start the same mission looks somewhat worse or better, so a swap must beat
    what it was accepted with, not only its re-judged figures:

    - unsafe: only if its peak grew by more than ``hold_slack_p_net`` since, or the candidate
      is ``unsafe_min_gain`` below the accepted peak (an unsafe mission is flown at risk: any
      real gain on what it was accepted with counts, and each such swap lowers that figure);
    - clearly safer: only if the candidate is ``min_peak_gain`` below the accepted peak too;
    - clearly better: only if it is ``min_improvement`` cheaper than the accepted cost too,
      at no higher peak than the accepted one.
    """
    if not a.upload or accepted is None or accepted.picture_id != picture_id:
        return False
    d = config or DecisionConfig()
    if a.reason is Reason.CURRENT_UNSAFE:
        return (a.current_peak_p_net <= accepted.peak_p_net + d.hold_slack_p_net
                and a.candidate_peak_p_net > accepted.peak_p_net - d.unsafe_min_gain)
    if a.reason is Reason.CLEARLY_SAFER:
        return a.candidate_peak_p_net > accepted.peak_p_net - d.min_peak_gain
    if a.reason is Reason.CLEARLY_BETTER:
        return (a.candidate_cost >= accepted.cost * (1.0 - d.min_improvement)
                or a.candidate_peak_p_net > accepted.peak_p_net)
    return False


# -- the decision with its memory -------------------------------------------------------------

KEPT_OUT = (Reason.LIMITS, Reason.CANDIDATE_UNSAFE, Reason.BAD_ROUTE, Reason.NOT_AT_GOAL)
"""Reasons for which a complete candidate is counted as rejected (``candidates_rejected``)."""


@dataclass(frozen=True)
class Situation:
    """What a cycle hands to :func:`decide`: a usable plan result, the problem (picture and
    vehicle state) it was planned for, and the flown mission as the daemon knows it."""

    candidate: PlanResult
    problem: PlanningProblem
    current_km: np.ndarray | None = None  # the flown mission's remaining waypoints (None: none)
    leg_start_km: np.ndarray | None = None  # where the leg to its first one began (None: unknown)
    now_s: float = 0.0  # daemon clock, s
    time_scale: float = 1.0  # vehicle seconds per daemon second


@dataclass(frozen=True)
class DecisionMemory:
    """Everything the decision remembers between candidates, as one value."""

    start_radar_ids: frozenset[str] = frozenset()  # known at start: the vehicle's mission knew them
    accepted: Accepted | None = None  # the flown mission as uploaded by us (None: not ours)
    swapped_s: float | None = None  # daemon time of the last accepted swap, s
    picture_planned: int = -1  # picture id of the last usable candidate
    last_decision: tuple[int, Reason] | None = None  # (picture id, reason) decided last
    waited_picture: int | None = None  # picture of the last interim answer waited for
    unsafe_unanswered: bool = False  # the flown mission is unsafe, no better route uploaded yet

    def uploaded(self, action: Action, t_s: float) -> DecisionMemory:
        """The memory once ``action``'s upload is on the vehicle (at daemon time ``t_s``)."""
        return replace(self, accepted=action.accepted, swapped_s=t_s, unsafe_unanswered=False)


class Act(Enum):
    UPLOAD = "upload"  # send action.route_km
    KEEP = "keep"  # the rules keep the flown mission
    HOLD = "hold"  # the rules would upload; hysteresis (:func:`held`) holds it back
    WAIT = "wait"  # an unsafe interim answer: plan again, take the next answer


@dataclass(frozen=True)
class Action:
    """What :func:`decide` chose, with the assessment it chose it by."""

    act: Act
    assessment: Assessment
    route_km: np.ndarray | None = field(default=None, compare=False)  # UPLOAD: what to send
    accepted: Accepted | None = None  # UPLOAD: the flown mission's figures once it is sent
    replan: bool = False  # the first usable candidate for its picture
    decision_changed: bool = False  # (picture, reason) differs from the last decision

    @property
    def kept_out(self) -> bool:
        """The candidate was refused for itself (limits, unsafe, bad route, not at goal)."""
        return self.act is Act.KEEP and self.assessment.reason in KEPT_OUT


def decide(situation: Situation, memory: DecisionMemory,
           config: DecisionConfig | None = None) -> tuple[Action, DecisionMemory]:
    """The decision on one candidate: :func:`assess` with what ``memory`` says about the flown
    mission (a new picture, new radars, settling), then :func:`held` and
    :func:`waits_for_search`. Returns the action and the memory after it; when an upload is
    carried out, :meth:`DecisionMemory.uploaded` gives the memory after that. Pure."""
    cfg = config or DecisionConfig()
    s, acc = situation, memory.accepted
    pid = s.problem.picture_id
    new_picture = acc is None or acc.picture_id != pid
    radar_ids = frozenset(site.id for site in s.problem.net.sites)
    known = memory.start_radar_ids if acc is None else acc.radar_ids
    settling = None
    if (not new_picture and memory.swapped_s is not None
            and (s.now_s - memory.swapped_s) * s.time_scale < cfg.settle_s):
        settling = acc
    a = assess(s.current_km, s.candidate, s.problem, cfg, leg_start_km=s.leg_start_km,
               new_picture=new_picture, new_threats=bool(radar_ids - known), settling=settling)
    marks = dict(replan=pid != memory.picture_planned,
                 decision_changed=(pid, a.reason) != memory.last_decision)
    # the flown mission is unsafe and this candidate does not replace it: plan again at once
    mem = replace(memory, picture_planned=pid, last_decision=(pid, a.reason),
                  unsafe_unanswered=unsafe_unanswered(a, cfg))
    if not a.upload:
        return Action(Act.KEEP, a, **marks), mem
    if held(a, acc, pid, cfg):
        return Action(Act.HOLD, a, **marks), mem
    if waits_for_search(a, s.candidate, cfg) and memory.waited_picture != pid:
        # once per picture; plan again at once: the search goes on
        return Action(Act.WAIT, a, **marks), replace(mem, waited_picture=pid,
                                                     unsafe_unanswered=True)
    # until the upload is on the vehicle (the swap window may be closed, the upload may fail)
    # an unsafe flown mission is still unanswered
    mem = replace(mem, unsafe_unanswered=a.current_peak_p_net > cfg.unsafe_p_net)
    route = np.asarray(s.candidate.waypoints_km, dtype=float) if a.route_km is None \
        else a.route_km
    return Action(Act.UPLOAD, a, route_km=route,
                  accepted=Accepted(pid, float(a.uploaded_peak_p_net), float(a.uploaded_cost),
                                    radar_ids), **marks), mem
