"""The replanning situation of the paper's section V, generic over planners.

:func:`fly_with_replanning` plans the original route on the threats known at the start, "flies"
it (the track of :func:`~stealth_onboard.physics.trajectory.sample_route`, every 0.1 km at the
scenario speed), and at the first pop-up trigger along the flown track takes the vehicle state
there (position and course of the track at that moment) and asks the planner to ``replan`` with
the new threat picture. The rest of the flight is the new route's track, timed from that
moment; later pop-ups along it are handled the same way, until the goal.

What each planner does on ``replan`` is its own business (the improved A* keeps its learned h,
D* repairs, SAS searches anew); this module only moves the vehicle, changes the picture and
keeps the books:

- the **route a vehicle would be given**: the waypoints of the route being flown that were
  reached before the takeover, the takeover point, then the new route's waypoints;
- the **flown track**: the flown prefix of the old track up to the takeover (a sample is
  interpolated at the exact trigger time when no sample falls on it) followed by the new
  route's track, with continuous distance and time, and ``leg`` indices into the given route;
- the planning time: ``runtime_s`` (every plan and replan, measured with ``time.perf_counter``
  around the planner calls only) and ``replan_s`` (the replans alone);
- what the planner answered each time. An incomplete route (APPROXIMATE, INFEASIBLE) is
  recorded and flown as far as it goes; the flight then does not reach the goal;
- the limit breaches: ``check_route`` on each route as it was given (from the vehicle's course
  at that moment), on the part of it that was flown, with indices into the given route; and
  ``check_track`` on the flown track.

The planner's own computation time is not flown: the replanned route starts where the vehicle
was at the trigger, as in the paper (a real vehicle would have moved on by the planning time).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from ..clock import wall_s
from ..physics.kinematics import wrap_pi
from ..physics.limits import Violation, check_route, check_track
from ..physics.trajectory import Track, sample_route
from ..planning.base import Planner
from ..planning.problem import PlanningProblem
from ..planning.result import PlannerStatus, PlanResult
from ..planning.termination import Never, Termination
from ..scenario import Scenario, problem_from_scenario

SPACING_KM = 0.1
"""Track sample spacing (km) of the flown track: at most this far apart."""

TerminationFactory = Callable[[], Termination]


@dataclass(frozen=True)
class ReplanRecord:
    """One replan: when and where it happened and what the planner answered."""

    t_s: float  # mission time of the takeover (the trigger time)
    position_km: tuple[float, float, float]  # vehicle position at the takeover
    course_rad: float  # vehicle course there (the paper's phi, from east CCW)
    activated: tuple[str, ...]  # ids of the pop-ups that triggered at this moment
    picture_id: int
    status: PlannerStatus
    seconds: float  # planner time of this replan
    route_index: int  # index of the takeover point in the given route
    message: str = ""

    def to_dict(self) -> dict:
        return {"t_s": self.t_s, "position_km": list(self.position_km),
                "course_rad": self.course_rad, "activated": list(self.activated),
                "picture_id": self.picture_id, "status": self.status.value,
                "seconds": self.seconds, "route_index": self.route_index,
                "message": self.message}


@dataclass
class FlightOutcome:
    """A flight of one planner through one scenario (with or without replanning)."""

    algorithm: str
    route_km: np.ndarray  # (N, 3): the waypoints the vehicle was given, in flight order
    track: Track  # what it flew, sampled at most every SPACING_KM
    runtime_s: float  # all planning time (the original plan and every replan)
    replan_s: float  # the replans alone
    replans: list[ReplanRecord]
    reached_goal: bool
    route_violations: list[Violation]  # check_route on each route given, where it was flown
    track_violations: list[Violation]  # check_track on track
    results: list[PlanResult] = field(default_factory=list)  # original plan, then each replan
    original_s: float = 0.0  # planner time of the original plan

    @property
    def n_replans(self) -> int:
        return len(self.replans)

    @property
    def violations(self) -> list[Violation]:
        return self.route_violations + self.track_violations

    @property
    def status(self) -> PlannerStatus:
        """The status of the answer whose route was flown to the end (the last one that
        carried a route; every answer is in ``statuses``)."""
        return _flying(self.results).status

    @property
    def distance_km(self) -> float:
        return self.track.length_km

    @property
    def statuses(self) -> list[PlannerStatus]:
        return [r.status for r in self.results]


def _timed(call, problem: PlanningProblem, termination: Termination):
    t0 = wall_s()
    res = call(problem, termination)
    return res, wall_s() - t0


# a replan's answers that carry no route: the vehicle keeps the one it flies
_NO_ROUTE = (PlannerStatus.INFEASIBLE, PlannerStatus.INVALID_START, PlannerStatus.INVALID_GOAL)


def _flying(results: list[PlanResult]) -> PlanResult:
    """The answer whose route was flown last: a replan with no route left the one before on."""
    return next((r for r in reversed(results) if r.status not in _NO_ROUTE), results[-1])


def _route_of(result: PlanResult, start_km) -> tuple[np.ndarray, str]:
    """The result's waypoints, starting at the problem's start (prepended if a planner left it
    out -- noted in the message)."""
    wp = np.asarray(result.waypoints_km, dtype=float).reshape(-1, 3)
    start = np.asarray(start_km, dtype=float).reshape(1, 3)
    if len(wp) == 0:
        return start, "planner returned no waypoints: the vehicle stays at its start"
    if np.linalg.norm(wp[0] - start[0]) > 1e-6:
        return np.vstack([start, wp]), "the planner's route did not start at the vehicle: " \
                                       "the start was prepended"
    return wp, ""


def _slice(track: Track, stop: int) -> Track:
    return Track(*(getattr(track, f)[:stop] for f in
                   ("xyz_km", "s_km", "t_s", "course_rad", "pitch_rad", "roll_rad", "leg")))


def _append(prefix: Track, rest: Track, leg_offset: int) -> Track:
    """``prefix`` followed by ``rest`` (whose first sample is ``prefix``'s last: dropped)."""
    s0 = prefix.s_km[-1] if len(prefix) else 0.0
    r = slice(1, None) if len(prefix) else slice(None)
    return Track(np.vstack([prefix.xyz_km, rest.xyz_km[r]]),
                 np.concatenate([prefix.s_km, s0 + rest.s_km[r] - rest.s_km[0]]),
                 np.concatenate([prefix.t_s, rest.t_s[r]]),
                 np.concatenate([prefix.course_rad, rest.course_rad[r]]),
                 np.concatenate([prefix.pitch_rad, rest.pitch_rad[r]]),
                 np.concatenate([prefix.roll_rad, rest.roll_rad[r]]),
                 np.concatenate([prefix.leg, rest.leg[r] + leg_offset]))


def _cut_at(track: Track, t_cut: float) -> Track:
    """The track up to mission time ``t_cut``, its last sample exactly at ``t_cut``.

    A sample is interpolated between the two around ``t_cut`` when none falls on it (the
    samples are at most 0.1 km apart, so a chord differs from a turn arc by under a metre);
    its attitude is the earlier sample's, its course interpolated.
    """
    t = track.t_s
    k = int(np.searchsorted(t, t_cut, side="left"))
    if (k < len(t) and (t[k] - t_cut) <= 1e-9) or k == 0:
        return _slice(track, min(k, len(t) - 1) + 1)
    k = min(k, len(t) - 1)
    f = (t_cut - t[k - 1]) / (t[k] - t[k - 1])
    p = track.xyz_km[k - 1] + f * (track.xyz_km[k] - track.xyz_km[k - 1])
    crs = track.course_rad[k - 1] + f * wrap_pi(track.course_rad[k] - track.course_rad[k - 1])
    head = _slice(track, k)
    return Track(np.vstack([head.xyz_km, p]),
                 np.append(head.s_km, head.s_km[-1] + np.linalg.norm(p - head.xyz_km[-1])),
                 np.append(head.t_s, t_cut), np.append(head.course_rad, wrap_pi(crs)),
                 np.append(head.pitch_rad, track.pitch_rad[k - 1]),
                 np.append(head.roll_rad, track.roll_rad[k - 1]),
                 np.append(head.leg, track.leg[k - 1]))


@dataclass
class _Segment:
    """One route the vehicle was given: its waypoints, the course it was given at, where its
    waypoint 0 sits in the combined route, and how far it was flown (None: to its end)."""

    waypoints_km: np.ndarray
    start_course_rad: float
    offset: int = 0
    cut_leg: int | None = None  # local index of the leg the takeover happened on
    turn_begun: bool = False  # the takeover was on the arc into waypoint cut_leg + 1
    cut_at_waypoint: bool = False  # the takeover was exactly at waypoint cut_leg


_WAYPOINT_KINDS = ("heading_change", "turn", "region")


def _flown_part(v: Violation, seg: _Segment) -> bool:
    if seg.cut_leg is None:
        return True
    if v.kind in _WAYPOINT_KINDS:
        last = seg.cut_leg + (1 if seg.turn_begun else 0) - (1 if seg.cut_at_waypoint else 0)
        return v.index <= last
    return v.index <= seg.cut_leg  # a leg (pitch): flown when the takeover is on or after it


def _route_violations(scenario: Scenario, segments: list[_Segment]) -> list[Violation]:
    """Each route as it was given (from the course the vehicle had then), on the part of it
    that was flown, with indices into the combined route.

    Checking the combined polyline instead would judge the last turn before a takeover with a
    leg cut short by the takeover point, and the takeover's heading change from a chord.
    """
    out: list[Violation] = []
    for seg in segments:
        for v in check_route(seg.waypoints_km, scenario.limits, scenario.region,
                             start_course_rad=seg.start_course_rad):
            if not _flown_part(v, seg):
                continue
            if seg.offset:
                g = v.index + seg.offset
                v = replace(v, index=g, message=v.message.replace(f"point {v.index} (",
                                                                  f"point {g} (", 1))
            out.append(v)
    return out


def _outcome(scenario: Scenario, algorithm: str, route: np.ndarray, track: Track,
             results: list[PlanResult], replans: list[ReplanRecord], original_s: float,
             goal_check: PlanningProblem, segments: list[_Segment]) -> FlightOutcome:
    replan_s = sum(r.seconds for r in replans)
    reached = bool(_flying(results).complete and goal_check.at_goal(track.xyz_km[-1])[0])
    route_v = _route_violations(scenario, segments)
    track_v = check_track(track.xyz_km, track.roll_rad, scenario.limits, scenario.region)
    return FlightOutcome(algorithm, route, track, original_s + replan_s, replan_s, replans,
                         reached, route_v, track_v, results, original_s)


def plan_original(scenario: Scenario, planner: Planner, all_threats: bool = False,
                  termination: TerminationFactory = Never,
                  spacing_km: float = SPACING_KM) -> FlightOutcome:
    """The original plan: one ``plan`` on the threats known at the start (every threat with
    ``all_threats``), flown to its end without replanning."""
    problem = problem_from_scenario(scenario, all_threats=all_threats)
    res, secs = _timed(planner.plan, problem, termination())
    route, note = _route_of(res, problem.start_km)
    if note:
        res = replace(res, message=(res.message + "; " if res.message else "") + note)
    track = sample_route(route, scenario.limits, spacing_km=spacing_km, t0_s=problem.t0_s,
                         start_course_rad=problem.start_course_rad)
    return _outcome(scenario, getattr(planner, "name", type(planner).__name__), route, track,
                    [res], [], secs, problem, [_Segment(route, problem.start_course_rad)])


def fly_with_replanning(scenario: Scenario, planner: Planner,
                        termination: TerminationFactory = Never,
                        spacing_km: float = SPACING_KM,
                        reset: bool = True, reaction_s: float = 0.0) -> FlightOutcome:
    """Fly ``scenario`` with ``planner``, replanning at every pop-up trigger along the way.

    ``termination`` makes a fresh :class:`Termination` for each planner call (default: run to
    completion). ``reset`` calls ``planner.reset()`` first so the flight starts from nothing.
    ``reaction_s`` (default 0, the paper's idealisation) is how long the vehicle flies on along
    its old route, with the new threat on, before the new route takes over: the time a real
    system needs to hear of the pop-up, plan and upload. Pop-ups that trigger in that time are
    taken into the same replan. A replan that finds no route (INFEASIBLE, INVALID_START,
    INVALID_GOAL: from a takeover near the region's edge every turn may leave it) is recorded
    and the vehicle flies on along the route it has, as the daemon keeps its mission.
    """
    if not (reaction_s >= 0.0 and np.isfinite(reaction_s)):
        raise ValueError(f"reaction_s must be a finite number >= 0, not {reaction_s!r}")
    if reset:
        planner.reset()
    name = getattr(planner, "name", type(planner).__name__)
    problem = problem_from_scenario(scenario)
    res, original_s = _timed(planner.plan, problem, termination())
    route, note = _route_of(res, problem.start_km)
    if note:
        res = replace(res, message=(res.message + "; " if res.message else "") + note)
    results = [res]
    segments = [_Segment(route, problem.start_course_rad)]
    track = sample_route(route, scenario.limits, spacing_km=spacing_km, t0_s=problem.t0_s,
                         start_course_rad=problem.start_course_rad)
    active = problem.active.copy()
    ids = [t.id for t in scenario.threats]
    replans: list[ReplanRecord] = []
    for _ in range(len(scenario.threats) + 1):  # each replan activates >= 1 pop-up
        trig = scenario.trigger_times(track.t_s, track.xyz_km)
        pending = np.flatnonzero(~active & np.isfinite(trig) & (trig < track.t_s[-1]))
        if pending.size == 0:
            break
        t_event = min(float(trig[pending].min()) + reaction_s, float(track.t_s[-1]))
        flown = _cut_at(track, t_event)
        here = flown.xyz_km[-1]
        newly = pending[trig[pending] <= t_event]
        active = active.copy()
        active[newly] = True
        if problem.at_goal(here)[0]:
            break  # already at the goal: the pop-up is on, but nothing is left to plan
        prev_leg = int(flown.leg[-1])
        base = route[:prev_leg + 1]
        takeover_at_wp = np.linalg.norm(base[-1] - here) <= 1e-9
        given = base if takeover_at_wp else np.vstack([base, here])
        idx = len(given) - 1
        problem = problem.moved_to(here, float(flown.course_rad[-1]), t0_s=t_event,
                                   active=active, picture_id=problem.picture_id + 1)
        res, secs = _timed(planner.replan, problem, termination())
        kept = res.status in _NO_ROUTE
        new_wp, note = _route_of(res, here)
        if kept:  # as the daemon keeps the mission it flies: no route replaces it
            note = "no route from here: the vehicle flies on along its route"
        if note:
            res = replace(res, message=(res.message + "; " if res.message else "") + note)
        results.append(res)
        replans.append(ReplanRecord(t_event, tuple(float(v) for v in here),
                                    float(flown.course_rad[-1]),
                                    tuple(ids[j] for j in newly), problem.picture_id,
                                    res.status, secs, idx, res.message))
        if kept:
            continue
        seg = segments[-1]
        seg.cut_leg = prev_leg - seg.offset
        seg.cut_at_waypoint = bool(takeover_at_wp)
        nxt = seg.waypoints_km[min(seg.cut_leg + 1, len(seg.waypoints_km) - 1)]
        seg.turn_begun = bool(abs(flown.roll_rad[-1]) > 1e-9 and np.linalg.norm(here - nxt)
                              < np.linalg.norm(here - seg.waypoints_km[seg.cut_leg]))
        route = np.vstack([given, new_wp[1:]])
        segments.append(_Segment(new_wp, problem.start_course_rad, idx))
        rest = sample_route(new_wp, scenario.limits, spacing_km=spacing_km, t0_s=t_event,
                            start_course_rad=problem.start_course_rad)
        track = _append(flown, rest, idx)
    return _outcome(scenario, name, route, track, results, replans, original_s, problem,
                    segments)

