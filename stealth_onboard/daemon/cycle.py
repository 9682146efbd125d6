"""One planning cycle of the daemon, apart from its link, threads and processes.

:class:`Cycle` takes the vehicle's state and the threat picture, makes the planner's request
(from the state predicted to when a swap would take effect), collects and judges the
planner's outcome, hands a usable one to :func:`.decision.decide` and carries out the action:
an upload (:mod:`.mission_swap`), keep, hold or wait. It keeps the cycle's bookkeeping: the
mission on the vehicle, the decision's memory, an unfinished plan's anchor, the goal.

What it needs of the service is :class:`CyclePorts` (the clock, STATUSTEXT, events, the
mission client and its timeouts, the mission download and the goal from it), the planner
worker (``submit``, ``poll``, ``stats``), the threat store and the vehicle view; so it runs in
a test without sockets or processes. The service decides when a cycle runs.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..link.messages import MavSeverity
from ..link.mission_client import MissionClient, MissionError, MissionTimeout, MissionTimeouts
from ..planning.result import PlannerStatus
from .config import DaemonConfig
from .decision import Act, DecisionMemory, Situation, decide
from .handshake import StartupError
from .mission_swap import (
    SwapError,
    VehicleMission,
    along_course,
    build_mission,
    entry_corner,
    first_ahead,
    mission_from_items,
    start_worth_keeping,
    swap_mission,
)
from .planner_worker import PlanRequest, Verdict, judge
from .problem import problem_for
from .vehicle import VehicleView

log = logging.getLogger("stealth_onboard.daemon.service")  # the daemon's log, as before

__all__ = ["EARLY_CYCLE_S", "SAME_WAYPOINT_KM", "UPLOAD_ALLOWANCE_S", "Cycle", "CyclePorts"]

EARLY_CYCLE_S = 0.25
"""A changed threat picture, an unfinished plan or a flown mission judged unsafe with no
better route found yet starts a cycle at once, but not sooner than this after the last."""
UPLOAD_ALLOWANCE_S = 0.3
"""Daemon seconds allowed for uploading a mission, setting its current item and confirming."""
SAME_WAYPOINT_KM = 1e-3
"""A downloaded waypoint within this of one sent is that one (lat/lon travel as 1e-7 deg)."""


@dataclass(frozen=True)
class CyclePorts:
    """What a cycle uses of the service."""

    clock: Callable[[], float]  # the daemon's time (the decision's and the vehicle view's)
    say: Callable[..., None]  # (text, severity): STATUSTEXT through the rate-limited reporter
    event: Callable[..., None]  # (kind, **fields): an event for the summary
    mission_client: Callable[[], MissionClient]  # the uploader's end of the link
    mission_timeouts: Callable[[], MissionTimeouts]  # in daemon seconds
    load_mission: Callable[..., VehicleMission | None]  # (origin): download, None if lost
    resolve_goal: Callable[..., DaemonConfig]  # (config, mission, origin): the goal taken


class Cycle:
    """The planning cycle and its bookkeeping (see the module docstring).

    ``worker``, ``store`` and ``origin`` are the service's, set once its start-up made them;
    ``config`` is the configuration planned with (start-up fits it to the airframe and the
    goal; a cycle may take the goal from a mission downloaded late)."""

    def __init__(self, config: DaemonConfig, ports: CyclePorts, vehicle: VehicleView,
                 counters, swap_margin_s: float, worker=None, store=None, origin=None):
        self.config = config
        self.ports = ports
        self.vehicle = vehicle
        self.counters = counters  # the service's Counters: the cycle's fields counted here
        self.swap_margin_s = swap_margin_s  # vehicle seconds short of its target to swap
        self.worker = worker
        self.store = store
        self.origin = origin
        self.mission: VehicleMission | None = None
        self.mission_dirty = False  # an upload failed: what is on the vehicle is unknown
        # what the decision remembers between candidates (decision.decide); its start radars
        # are those known at the start (the threats file): the mission found on the vehicle is
        # taken to be chosen with them, so only later ones count as new (decision rule 4)
        self.memory = DecisionMemory()
        # where an unfinished (best-so-far) plan started: planning resumes from the same
        # state next cycle while the vehicle has not reached it, so a route too long for one
        # budget completes over a few cycles: (start_km, course_rad, picture_id)
        self.anchor: tuple[np.ndarray, float, int] | None = None
        self.was_alive = False
        self.goal_reached = False
        self.closest_to_goal_km = math.inf  # the vehicle's fixes' nearest to the goal (3D)
        self.goal_missed_seq: int | None = None  # the last waypoint passed off the goal
        self._restarts_told = 0  # planner process restarts already reported

    def wants_early(self) -> bool:
        """A plan left unfinished, or an unsafe flown mission without a better route yet:
        the next cycle starts early (at most every EARLY_CYCLE_S)."""
        return self.anchor is not None or self.memory.unsafe_unanswered

    def run(self, now: float) -> None:
        """One cycle at daemon time ``now``: hold while the vehicle is lost, find the goal
        and the mission when unknown, collect and act on the last plan, submit the next."""
        self.counters.cycles += 1
        if not self.vehicle.alive(now):
            if self.was_alive:
                self.counters.vehicle_lost += 1
                log.warning("event=vehicle_lost")
                self.was_alive = False
            self.counters.holds += 1
            self.ports.say("vehicle lost: holding", MavSeverity.WARNING)
            return
        if not self.was_alive:
            log.info("event=vehicle_back")
            self.was_alive = True
        if self.config.goal is None and self.mission is None:
            self._goal_from_a_new_download()
        if self.config.goal is None or not self.vehicle.has_position:
            return
        if self.mission is None or self.mission_dirty:
            self.load_vehicle_mission()
            self.mission_dirty = self.mission is None
        self.collect(now)
        if self.at_goal():
            return
        self._submit(now)

    def _goal_from_a_new_download(self) -> None:
        """No goal and no mission: the start-up download was lost (a lossy link). Download
        again, each cycle until it arrives, and take the goal from its last waypoint."""
        self.load_vehicle_mission()
        if self.mission is None:
            return
        try:
            self.config = self.ports.resolve_goal(self.config, self.mission, self.origin)
        except StartupError as exc:  # a goal outside the region: told, and still no goal
            log.error("event=goal_rejected detail=%r", str(exc))
            self.ports.say(f"no goal: {exc}"[:50], MavSeverity.ERROR)

    def can_act(self, now: float) -> bool:
        """A plan result may be judged and uploaded now (what a cycle checks first)."""
        return (self.vehicle.alive(now) and self.was_alive and self.config.goal is not None
                and self.vehicle.has_position and self.mission is not None
                and not self.mission_dirty and not self.goal_reached)

    def _last_seq_reached(self) -> bool:
        """The vehicle reported the known mission's last waypoint reached (it now loiters
        there)."""
        m = self.mission
        return (m is not None and not self.mission_dirty and len(m.waypoints_km) > 0
                and self.vehicle.reached_seq == m.first_seq + len(m.waypoints_km) - 1)

    def mission_over(self) -> bool:
        """The flown mission is over and the goal was not reached: its last waypoint was
        passed abeam off the goal (a set-current onto it from too close to turn in), and the
        vehicle circles there. Nothing is left of it to keep: any valid route is uploaded."""
        return self.goal_missed_seq is not None and self._last_seq_reached()

    def at_goal(self) -> bool:
        """The vehicle reached the mission's last waypoint, at the goal: nothing left to plan.
        Reached means a fix within the goal radius, not only the waypoint reported reached."""
        if self.goal_reached:
            return True
        m = self.mission
        if not self._last_seq_reached():
            return False
        if (np.linalg.norm(m.waypoints_km[-1] - np.array(self.config.goal.xyz_km))
                > self.config.goal.radius_km):
            return False
        if self.closest_to_goal_km > self.config.goal.radius_km:
            if self.goal_missed_seq != self.vehicle.reached_seq:
                self.goal_missed_seq = self.vehicle.reached_seq
                log.warning("event=goal_missed closest_km=%.3f radius_km=%.3f",
                            self.closest_to_goal_km, self.config.goal.radius_km)
                self.ports.event("goal_missed", closest_km=round(self.closest_to_goal_km, 3))
                self.ports.say("GOAL missed: planning on", MavSeverity.WARNING)
            return False
        self.goal_reached = True
        log.info("event=goal_reached")
        self.ports.event("goal_reached")
        self.ports.say("GOAL reached: planning stopped", MavSeverity.INFO)
        return True

    def _problem(self, now: float):
        speed = self.config.limits.speed_m_s
        picture = self.store.snapshot()
        anchor = self.anchor
        if anchor is not None and anchor[2] == picture.picture_id and self._ahead(anchor[0]):
            start, course = anchor[0], anchor[1]
        else:
            # the swap takes effect when planning (at most the budget) and the upload are
            # done: the result is acted on as soon as it is ready. When the last plan was
            # unfinished, start far enough ahead that the early cycles that follow may resume
            # from here (see _ahead) two or three times
            ahead = self._swap_lead_s() if anchor is None else (
                3.0 * self._slot_s() + self.swap_margin_s / self.vehicle.time_scale)
            start = self.vehicle.predicted_km(self.origin, now, ahead, speed)
            start = np.clip(start, self.config.region.lo, self.config.region.hi)
            course = self.vehicle.course_rad()
        return problem_for(self.config, picture, start, course, now)

    def _swap_lead_s(self) -> float:
        """Daemon seconds from submitting a plan to its mission taking effect: the budget,
        then the upload and set-current (UPLOAD_ALLOWANCE_S)."""
        return self.config.cycle.budget_s + UPLOAD_ALLOWANCE_S

    def _slot_s(self) -> float:
        """Daemon seconds from submitting an unfinished plan's continuation to its result
        taking effect: the early cycle's wait, then the swap lead."""
        return EARLY_CYCLE_S + self._swap_lead_s()

    def _ahead(self, point_km) -> bool:
        """``point_km`` lies ahead of the vehicle by more than it flies while one more slot of
        planning finishes and is uploaded, plus the swap margin (vehicle seconds)."""
        along, _ = along_course(point_km, self.vehicle.local_km(self.origin),
                                self.vehicle.course_rad())
        vehicle_s = self.swap_margin_s + self._slot_s() * self.vehicle.time_scale
        return along > self.config.limits.speed_m_s * vehicle_s / 1000.0

    def _submit(self, now: float) -> None:
        try:
            problem = self._problem(now)
        except ValueError as exc:
            log.warning("event=no_problem error=%r", str(exc))
            return
        self.worker.submit(PlanRequest.of(problem, request_s=now, cycle=self.counters.cycles,
                                          seed_km=self.flown_route()))
        self.counters.plans_submitted += 1

    def flown_route(self):
        """The mission being flown as a route: where its current leg began, then the
        waypoints still to fly (None when no mission is known). Offered to the planner
        (``planner.offer``), so a candidate is never worse than flying on."""
        if self.mission is None or self.mission_dirty or self.mission_over():
            return None
        seq = self.vehicle.mission_seq
        rest = self.mission.remaining_km(seq)
        if len(rest) == 0:
            return None
        return np.vstack([self._leg_start().reshape(1, 3), rest])

    def _leg_start(self) -> np.ndarray:
        """Where the leg being flown began: the waypoint before the current one, or for the
        first one the route's start (flown from wherever the vehicle was: the vehicle itself
        when that is not known)."""
        leg_from = self.mission.leg_start_km(self.vehicle.mission_seq)
        if leg_from is None:
            leg_from = self.vehicle.local_km(self.origin)
        return np.asarray(leg_from, dtype=float)

    def _tell_restarts(self) -> None:
        """A planner process replaced since the last look: log, record, STATUSTEXT."""
        n = self.worker.stats.restarts
        if n > self._restarts_told:
            self._restarts_told = n
            why = self.worker.last_restart
            log.warning("event=planner_restarted count=%d reason=%r", n, why)
            self.ports.event("planner_restarted", count=n, reason=why)
            self.ports.say(f"PLANNER restarted: {why}", MavSeverity.WARNING)

    def collect(self, now: float) -> None:
        self._tell_restarts()
        outcome = self.worker.poll()
        if outcome is None:
            return
        self.counters.cycle_ms.append(outcome.elapsed_s * 1000.0)
        verdict = judge(outcome, self.store.picture_id, now, self.config.cycle.period_s * 1.5)
        if outcome.over_budget:
            self.ports.say(f"PLAN over budget {outcome.elapsed_s * 1000:.0f} ms",
                           MavSeverity.NOTICE)
        if verdict is Verdict.APPROXIMATE:
            self.counters.plans_approximate += 1
            p = outcome.request.problem
            self.anchor = (np.array(p.start_km), float(p.start_course_rad), p.picture_id)
            return
        self.anchor = None
        if verdict in (Verdict.STALE_PICTURE, Verdict.TOO_OLD):
            self.counters.plans_stale += 1
            return
        if verdict is Verdict.FAILED:
            self.counters.plans_failed += 1
            if outcome.lost:  # its process was lost: told as the restart (_tell_restarts)
                log.warning("event=plan_failed detail=%r", outcome.error)
                return
            status = outcome.result.status if outcome.result is not None else None
            detail = outcome.error or (status.value if status else "")
            log.warning("event=plan_failed detail=%r", detail)
            if status is PlannerStatus.INFEASIBLE:
                self.ports.say("no feasible route: keeping mission", MavSeverity.WARNING)
            else:
                self.ports.say(f"PLAN failed: {detail}"[:50], MavSeverity.WARNING)
            return
        self.counters.plans_usable += 1
        self._consider(outcome, now)

    def _consider(self, outcome, now: float) -> None:
        """Hand a usable result to :func:`.decision.decide`, then carry out its action."""
        result = outcome.result
        problem = outcome.request.problem
        current = (None if self.mission is None or self.mission_dirty or self.mission_over()
                   else self.mission.remaining_km(self.vehicle.mission_seq))
        if log.isEnabledFor(logging.DEBUG):  # formatting whole routes costs, every cycle
            log.debug("event=candidate_route current=%s candidate=%s",
                      _km(current) if current is not None else "-", _km(result.waypoints_km))
        leg_start = None if current is None else self._leg_start()
        action, self.memory = decide(
            Situation(result, problem, current, leg_start, now, self.vehicle.time_scale),
            self.memory, self.config.decision)
        a = action.assessment
        log.info("event=candidate upload=%s reason=%s current_peak=%.3f candidate_peak=%.3f "
                 "start_km=%s course_deg=%.1f seq=%s current_next=%s candidate_next=%s",
                 a.upload, a.reason.value, a.current_peak_p_net, a.candidate_peak_p_net,
                 _km(problem.start_km), math.degrees(problem.start_course_rad),
                 self.vehicle.mission_seq, _km(current[:2]) if current is not None else "-",
                 _km(result.waypoints_km[1:3]))
        figures = dict(decision=a.reason.value, current_peak=_finite(a.current_peak_p_net),
                       candidate_peak=_finite(a.candidate_peak_p_net))
        if action.replan:
            self.counters.replans += 1
            self.ports.event("replan", picture_id=problem.picture_id,
                        planning_ms=round(outcome.elapsed_s * 1000.0, 2), **figures)
        # each change of the decision's reason, so a record shows how a picture was answered
        # in the end (an upload the first decision wanted may be postponed, and the flown
        # mission found safe again a cycle later)
        if action.decision_changed:
            self.ports.event("decision", picture_id=problem.picture_id, **figures)
        if action.act is Act.KEEP:
            if action.kept_out:
                self.counters.candidates_rejected += 1
                log.info("event=candidate_kept_out reason=%s detail=%r", a.reason.value,
                         a.detail)
            return
        if action.act is Act.HOLD:
            self.counters.uploads_held += 1
            return
        if action.act is Act.WAIT:
            self.counters.uploads_waited += 1
            self.ports.event("waited", picture_id=problem.picture_id, **figures)
            return
        if not self._swap_window_open():
            self.counters.uploads_postponed += 1
            return
        if self._swap(action.route_km, a.reason.value):
            self.memory = self.memory.uploaded(action, self.ports.clock())

    def _swap_window_open(self) -> bool:
        """The vehicle is well short of its current target (ArduPilot writes in place)."""
        if self.mission is None or self.mission_dirty or self.vehicle.mission_seq is None:
            return True
        i = self.vehicle.mission_seq - self.mission.first_seq
        if not 0 <= i < len(self.mission.waypoints_km):
            return True
        here = self.vehicle.local_km(self.origin)
        left_km = float(np.linalg.norm((self.mission.waypoints_km[i] - here)[:2]))
        need_km = self.config.limits.speed_m_s * self.swap_margin_s / 1000.0
        return left_km > need_km

    def _swap(self, route_km, reason: str) -> bool:
        home = self.vehicle.home
        home_lla = None if home is None else (home.lat_deg, home.lon_deg, home.alt_m)
        # the route's first point (the vehicle's predicted position) is flown to only when it
        # lies well ahead on the vehicle's course (a resumed plan's start): a point just ahead
        # is passed before the upload takes effect (docs/operations.md, "Each cycle"). It is
        # then uploaded as the corner where the planned start turn is anticipated
        route_km = np.asarray(route_km, dtype=float)
        margin_km = self.config.limits.speed_m_s * self.swap_margin_s / 1000.0
        here, course = self.vehicle.local_km(self.origin), self.vehicle.course_rad()
        entry = (entry_corner(route_km, here, course, self.config.limits)
                 if start_worth_keeping(route_km[0], here, course, margin_km) else None)
        new = build_mission(route_km, self.origin, self._home_first, home_lla,
                            self.vehicle.sysid, self.vehicle.compid, entry_km=entry,
                            here_km=here)
        t0 = self.ports.clock()

        def first_seq() -> int:  # once the upload is accepted: the vehicle has flown on
            now_km = self.vehicle.predicted_km(self.origin, self.ports.clock(), 0.0,
                                               self.config.limits.speed_m_s)
            return new.first_seq + first_ahead(new.waypoints_km, now_km,
                                               self.vehicle.course_rad())

        failure: SwapError | None = None
        try:
            current_seq = swap_mission(self.ports.mission_client(), new, first_seq,
                                       self.ports.mission_timeouts(),
                                       skip_seq0=self._home_first,
                                       restart_leg=self._home_first)
        except SwapError as exc:
            failure = exc
            current_seq = self.finish_unacknowledged(exc, new, first_seq)
        if current_seq is None:
            self.counters.uploads_failed += 1
            self.mission_dirty = True
            self._record_mission(new.waypoints_km, "failed")
            log.warning("event=upload_failed step=%s detail=%r", failure.step, failure.detail)
            self.ports.event("upload_failed", step=failure.step, detail=failure.detail)
            self.ports.say(f"UPLOAD failed at {failure.step}: retrying", MavSeverity.ERROR)
            return False
        self.mission = new
        self.mission_dirty = False
        self.vehicle.mission_seq = current_seq
        self.vehicle.reached_seq = None  # a seq of the mission replaced
        self.goal_missed_seq = None
        self.counters.uploads_ok += 1
        log.info("event=upload_ok reason=%s waypoints=%d seconds=%.3f", reason,
                 len(new.waypoints_km), self.ports.clock() - t0)
        self.ports.event("upload_ok", reason=reason, picture_id=self.store.picture_id,
                    waypoints=len(new.waypoints_km))
        self.ports.say(f"NEW ROUTE {len(new.waypoints_km)} wp ({reason})", MavSeverity.INFO)
        self._record_mission(new.waypoints_km, "ok")
        return True

    def finish_unacknowledged(self, exc: SwapError, new: VehicleMission,
                               first_seq) -> int | None:
        """An upload that timed out may still have been accepted: the vehicle's final ACK was
        lost, and a vehicle does not ACK a repeated last item again. When the mission
        downloaded now is the one sent, the swap is finished (current item set, confirmed)
        and its seq returned; None when it is not (or the link fails again)."""
        if exc.step != "upload" or not isinstance(exc.__cause__, MissionTimeout):
            return None
        client = self.ports.mission_client()
        try:
            got = mission_from_items(client.download(), self.origin, self._home_first)
            if (len(got.items) != len(new.items)
                    or got.waypoints_km.shape != new.waypoints_km.shape
                    or not np.allclose(got.waypoints_km, new.waypoints_km, rtol=0.0,
                                       atol=SAME_WAYPOINT_KM)):
                return None
            seq = first_seq()
            client.set_current(seq)
            if self._home_first:  # as swap_mission's restart_leg (ArduPlane)
                client.set_current(seq)
        except MissionError as exc2:
            log.info("event=upload_check_failed detail=%r", str(exc2))
            return None
        log.info("event=upload_unacknowledged_but_on_board waypoints=%d", len(new.waypoints_km))
        return seq

    def _record_mission(self, waypoints_km, outcome: str) -> None:
        """Every upload attempt as a QGC WPL file: ``upload-NNNN-ok`` or ``-failed``."""
        d = self.config.logs.missions_dir
        if d is None:
            return
        from ..mission.export import export_mission

        n = self.counters.uploads_ok + self.counters.uploads_failed
        path = Path(d) / f"upload-{n:04d}-{outcome}.waypoints"
        try:
            export_mission(path, np.asarray(waypoints_km), origin=self.origin, threats=())
        except (OSError, ValueError) as exc:
            log.warning("event=mission_record_failed path=%s error=%r", path, str(exc))



    def track_goal_distance(self) -> None:
        """The nearest the vehicle's fixes have come to the goal (what 'reached' is judged by:
        an autopilot reports its last waypoint reached when abeam, however far off)."""
        goal = self.config.goal
        if goal is None or self.origin is None:
            return
        d = float(np.linalg.norm(self.vehicle.local_km(self.origin) - np.array(goal.xyz_km)))
        self.closest_to_goal_km = min(self.closest_to_goal_km, d)

    @property
    def _home_first(self) -> bool:
        return self.vehicle.flavour == "ardupilot"

    def load_vehicle_mission(self) -> None:
        """Download the vehicle's mission; a failed download leaves the one known."""
        mission = self.ports.load_mission(self.origin)
        if mission is not None:
            self.mission = mission


def _finite(v: float) -> float | None:
    """A figure for the JSON summary: rounded, None for NaN (not computed)."""
    return round(float(v), 4) if math.isfinite(v) else None


def _km(points) -> str:
    """Points (km) for a log line: ``x,y,z;x,y,z`` to 10 m."""
    return ";".join(",".join(f"{v:.2f}" for v in p) for p in np.asarray(points).reshape(-1, 3))
