"""The companion-computer daemon: ``startup() -> main_loop() -> shutdown()``.

Three threads, none waiting for another:

- the **main loop** owns the link's receiving side: it dispatches telemetry and THREAT_REPORTs,
  runs the cycle (default 1 Hz), and performs mission swaps (bounded by the mission timeouts);
- the **heartbeat** thread sends our HEARTBEAT (MAV_TYPE_ONBOARD_CONTROLLER, component
  MAV_COMP_ID_PATHPLANNER) at 1 Hz whatever the main loop is doing;
- the **planner worker** plans each cycle's copied request under the cycle's budget, in a
  child process by default (:mod:`.planner_process`, ``planner.isolation``); its results are
  stamped and judged before use. A planner process that dies or hangs is replaced.

Start-up is the exchange of :mod:`.handshake` (vehicle, home, parameters, mission, goal).
Each cycle: snapshot the vehicle state and the threat picture; collect the worker's last
result (dropped if stale, approximate or failed); hand a usable one to
:func:`.decision.decide`, which returns the action (upload, keep, hold, wait) and the
decision's memory, one value; carry out an upload (:mod:`.mission_swap`); then submit the
next request, from the vehicle's state predicted to when a swap would take effect. Errors
are states: counted, logged, told to the ground station by rate-limited STATUSTEXT
(:mod:`.status`), never a crash of the loop.
Signal handlers only set a flag; shutdown is bounded.
"""

from __future__ import annotations

import json
import logging
import math
import threading
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from ..clock import MONOTONIC, SteppedClock
from ..link.connection import Connection
from ..link.errors import LinkError, LinkTimeout
from ..link.lockstep import LockstepParticipant
from ..link.messages import (
    GlobalPositionInt,
    LockstepStep,
    MavSeverity,
    MavType,
    Message,
    ThreatReport,
)
from ..link.mission_client import MissionClient, MissionError, MissionTimeout, MissionTimeouts
from ..physics import kernel
from ..planning.result import PlannerStatus
from .config import DaemonConfig
from .decision import Act, DecisionMemory, Situation, decide
from .handshake import Handshake, StartupError
from .lockstep import LockstepWorker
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
from .planner_process import PlannerProcessError, make_worker, warm_up_kernel
from .planner_worker import PlannerWorker, PlanRequest, Verdict, judge
from .problem import problem_for
from .status import StatusReporter
from .threat_store import ThreatStore
from .vehicle import VehicleView

log = logging.getLogger(__name__)

__all__ = ["Counters", "Daemon", "DaemonOptions", "StartupError"]

EARLY_CYCLE_S = 0.25
"""A changed threat picture, an unfinished plan or a flown mission judged unsafe with no
better route found yet starts a cycle at once, but not sooner than this after the last."""
UPLOAD_ALLOWANCE_S = 0.3
"""Daemon seconds allowed for uploading a mission, setting its current item and confirming."""
SAME_WAYPOINT_KM = 1e-3
"""A downloaded waypoint within this of one sent is that one (lat/lon travel as 1e-7 deg)."""
MIN_LINK_WAIT_S = 0.15
"""Daemon seconds a mission-protocol wait is never shorter than, however fast the vehicle's
clock runs (a loaded machine's scheduling, a relay's hop)."""
LOCKSTEP_LINK_WAIT_S = 0.25
"""Wall seconds of a mission-protocol wait in lock-step: the simulation stands still while
the daemon waits (a lost datagram costs no simulation time), so a short wait only saves wall
time; it is still far longer than a loopback answer takes (a late answer taken for a lost
one sends a copy more, which the lossy relay draws for as a copy of its own)."""


@dataclass
class Counters:
    cycles: int = 0
    plans_submitted: int = 0
    plans_usable: int = 0
    plans_approximate: int = 0  # best-so-far results, never uploaded
    plans_stale: int = 0
    plans_failed: int = 0
    replans: int = 0  # complete, checked routes found for a new threat picture
    uploads_ok: int = 0
    uploads_failed: int = 0
    uploads_postponed: int = 0  # the vehicle was too close to its target to swap safely
    uploads_held: int = 0  # "unsafe" but no worse than when chosen for the same picture
    uploads_waited: int = 0  # an unsafe interim answer: the next one is waited for
    candidates_rejected: int = 0  # complete routes the decision kept out (limits, unsafe...)
    reports_accepted: int = 0
    reports_rejected: int = 0
    vehicle_lost: int = 0
    holds: int = 0  # cycles skipped because the vehicle was lost
    cycle_ms: list[float] = field(default_factory=list)  # planning time per finished request


@dataclass(frozen=True)
class DaemonOptions:
    """Run-time options beyond the configuration file (from the command line)."""

    goal_lla: tuple[float, float, float] | None = None  # --goal LAT,LON,ALT (m AMSL)
    threats: tuple = ()  # known threats from --threats (local km, in the config's origin)
    summary_path: Path | None = None  # --summary: a JSON summary written at exit
    vehicle_timeout_s: float = 30.0  # wait this long for the first vehicle heartbeat
    heartbeat_timeout_s: float = 3.0  # the vehicle is lost after this long without one
    # vehicle seconds: against a simulator k times faster than real time each wait is 1/k as
    # long (at least MIN_LINK_WAIT_S), as the autopilot's own mission timers are
    mission_timeouts: MissionTimeouts = field(default_factory=lambda: MissionTimeouts(
        response_s=1.0, item_s=1.0, max_retries=5, operation_s=15.0))
    swap_margin_s: float = 3.0  # vehicle seconds short of its target needed to swap
    lockstep: bool = False  # --lockstep: the clock is LOCKSTEP_STEP's (replays; lockstep.py)


class Daemon:
    """The replanning service (see the module docstring)."""

    def __init__(self, config: DaemonConfig, options: DaemonOptions | None = None,
                 planner=None, clock=MONOTONIC.now):
        self.config = config
        self.options = options or DaemonOptions()
        self.clock = clock  # the cycle's, the decision's and the vehicle view's time
        # the link's waits (the start-up exchange, answers from the vehicle) are wall time; in
        # lock-step the clock is the simulation's, set by each LOCKSTEP_STEP, and does not move
        # while the daemon waits for an answer
        self.link_clock = clock
        self.lockstep: LockstepParticipant | None = None
        self._step_worked = False  # the main loop has run on the open step
        if self.options.lockstep:
            stepped = SteppedClock()
            self.clock, self.link_clock = stepped.now, MONOTONIC.now
            self.lockstep = LockstepParticipant(stepped, self._send)
        self.counters = Counters()
        self.stop_requested = threading.Event()
        self.vehicle = VehicleView(config.link.vehicle_sysid, config.link.vehicle_compid,
                                   self.options.heartbeat_timeout_s)
        self.status = StatusReporter.from_config(config.statustext)
        self._planner = planner
        self.conn: Connection | None = None
        self.worker: PlannerWorker | None = None
        self.store: ThreatStore | None = None
        self.origin = config.origin
        self.mission: VehicleMission | None = None
        self.mission_dirty = False  # an upload failed: what is on the vehicle is unknown
        self.bank_limit_deg: float | None = None  # the autopilot's bank limit, deg
        self.cruise_speed_m_s: float | None = None  # the autopilot's cruise speed, m/s
        self.configured_limits = config.limits  # what the planner is given: see startup
        self._hb_thread: threading.Thread | None = None
        self._last_cycle_s = -math.inf
        self._was_alive = False
        self.goal_reached = False
        self.closest_to_goal_km = math.inf  # the vehicle's fixes' nearest to the goal (3D)
        self._goal_missed_seq: int | None = None  # the last waypoint passed off the goal
        self._picture_changed = False  # a report changed the picture since the last cycle
        # where an unfinished (best-so-far) plan started: planning resumes from the same
        # state next cycle while the vehicle has not reached it, so a route too long for one
        # budget completes over a few cycles: (start_km, course_rad, picture_id)
        self._anchor: tuple[np.ndarray, float, int] | None = None
        # what the decision remembers between candidates (decision.decide); its start radars
        # are those known at the start (the threats file): the mission found on the vehicle is
        # taken to be chosen with them, so only later ones count as new (decision rule 4)
        self.memory = DecisionMemory()
        self.handshake = Handshake(self.options, self.vehicle, clock=lambda: self.link_clock(),
                                   send=self._send, say=self._say, event=self._event,
                                   wait_messages=self._wait_messages,
                                   mission_client=self._mission_client)
        self._restarts_told = 0  # planner process restarts already reported
        self.events: list[dict] = []  # what happened, stamped with the vehicle's clock

    # -- life cycle ---------------------------------------------------------------------------

    def run(self) -> int:
        """startup, main loop, shutdown; 0 on a clean stop, 1 if the start failed."""
        try:
            self.startup()
        except (StartupError, LinkError) as exc:
            log.error("event=startup_failed reason=%r", str(exc))
            self.shutdown()
            return 1
        try:
            self.main_loop()
        finally:
            self.shutdown()
        return 0

    def request_stop(self, *_args) -> None:
        """For signal handlers: only sets a flag."""
        self.stop_requested.set()

    def startup(self) -> None:
        cfg = self.config
        self._make_missions_dir()
        self.conn = Connection(cfg.link.url, source_system=cfg.link.sysid,
                               source_component=cfg.link.compid, signing=cfg.link.signing,
                               tlog_path=cfg.logs.tlog, baud=cfg.link.baud)
        self._hb_thread = threading.Thread(target=self._heartbeats, name="heartbeat",
                                           daemon=True)
        self._hb_thread.start()
        log.info("event=started url=%s sysid=%d compid=%d", cfg.link.url, cfg.link.sysid,
                 cfg.link.compid)
        # the planner (its process) starts and warms up while the vehicle is looked for; an
        # injected planner object plans in a thread
        self.worker = make_worker(cfg, self._planner).start(wait=False)
        if self.lockstep is not None:  # planning is charged to simulation time: its budget
            self.worker = LockstepWorker(self.worker, self.clock, cfg.cycle.budget_s)
        warm_up_kernel()  # the decision prices routes (P_Net) in this process too
        hs = self.handshake
        hs.wait_for_vehicle()
        self._was_alive = True
        if self.origin is None:
            self.origin = hs.home_origin()
        self.store = ThreatStore(self.origin, cfg.reports,
                                 tuple(cfg.known_threats) + tuple(self.options.threats))
        self.memory = DecisionMemory(start_radar_ids=frozenset(self.store.snapshot().ids))
        hs.request_streams()
        self.bank_limit_deg = hs.check_bank_limit(self.config)
        self.cruise_speed_m_s = hs.check_cruise_speed(self.configured_limits,
                                                      self.config.speed_tolerance_pct)
        self.config = hs.plan_with_airframe(self.config, self.configured_limits,
                                            self.cruise_speed_m_s, self.bank_limit_deg)
        self._load_vehicle_mission()
        # the planner process is ready before the first cycle (no compilation inside one);
        # meanwhile the link is read, so what the vehicle and the emitters send during the
        # warm-up is taken in (in lock-step the simulation waits for the daemon instead)
        until = MONOTONIC.now() + cfg.planner.start_timeout_s
        while (self.lockstep is None and not self.worker.ready_now()
               and not self.stop_requested.is_set() and MONOTONIC.now() < until):
            self._pump(0.05)
        try:
            self.worker.wait_ready(abort=self.stop_requested)
        except PlannerProcessError as exc:
            if self.stop_requested.is_set():
                return  # stopped during the start: the loop ends at once, shutdown follows
            raise StartupError(f"planner process: {exc}") from exc
        self.config = hs.resolve_goal(self.config, self.mission, self.origin)
        kernel.warm_up()  # this process prices routes too (the decision): compiled before cycles

    def main_loop(self) -> None:
        period = self.config.cycle.period_s
        while not self.stop_requested.is_set():
            self._pump(0.02)
            now = self.clock()
            # a finished plan is acted on at once, not at the next tick
            if self.worker is not None and self.worker.ready() and self._can_act(now):
                self._collect(now)
            # a changed threat picture, a plan left unfinished, or an unsafe flown mission
            # without a better route yet starts the next cycle at once (at most every
            # EARLY_CYCLE_S), each with its own budget
            early = ((self._picture_changed or self._anchor is not None
                      or self.memory.unsafe_unanswered)
                     and now - self._last_cycle_s >= EARLY_CYCLE_S)
            if early or now - self._last_cycle_s >= period:
                self._last_cycle_s = now
                self._picture_changed = False
                self._cycle(now)
            msg = self.status.tick(now)
            if msg is not None:
                self._send(msg)

    def shutdown(self) -> None:
        if self.worker is not None:
            self.worker.stop(timeout_s=2.0)
        self.stop_requested.set()
        if self._hb_thread is not None:
            self._hb_thread.join(timeout=2.0)
        if self.conn is not None:
            self.conn.close()
        if self.options.summary_path is not None:
            self.options.summary_path.write_text(json.dumps(self.summary(), indent=1))
        log.info("event=stopped %s", " ".join(f"{k}={v}" for k, v in self._counts().items()))

    # -- reporting ----------------------------------------------------------------------------

    def _counts(self) -> dict:
        c = asdict(self.counters)
        c.pop("cycle_ms")
        return c

    def summary(self) -> dict:
        """Counters and cycle times (ms) of the session, for --summary and the replay."""
        ms = np.array(self.counters.cycle_ms, dtype=float)
        stats = self.worker.stats if self.worker is not None else None
        out = self._counts()
        out.update({
            "budget_ms": self.config.cycle.budget_ms,
            "cycle_ms": ({"p50": float(np.percentile(ms, 50)), "p99": float(np.percentile(ms, 99)),
                          "max": float(ms.max()), "count": int(ms.size)} if ms.size
                         else {"p50": None, "p99": None, "max": None, "count": 0}),
            "over_budget_cycles": stats.over_budget if stats else 0,
            "planner_errors": stats.errors if stats else 0,
            "planner_restarts": stats.restarts if stats else 0,
            "planner_peak_rss_mb": getattr(self.worker, "child_peak_rss_mb", None),
            "bank_limit_deg": self.bank_limit_deg,
            "cruise_speed_m_s": self.cruise_speed_m_s,
            "planned_speed_m_s": self.config.limits.speed_m_s,
            "planned_max_roll_deg": self.config.limits.max_roll_deg,
            "link": asdict(self.conn.stats) if self.conn is not None else None,
            "threat_store": self._store_stats(),
            "goal_reached": self.goal_reached,
            "peak_rss_mb": _peak_rss_mb(),
            "lockstep_steps": self.lockstep.steps if self.lockstep is not None else None,
            "events": self.events,
        })
        return out

    def _store_stats(self) -> dict | None:
        if self.store is None:
            return None
        s = self.store.stats
        return {"accepted": s.accepted, "rejected": s.rejected_total,
                "rejected_by_reason": {k.value if hasattr(k, "value") else str(k): v
                                       for k, v in s.rejected.items()},
                "picture_id": self.store.picture_id}

    def _event(self, kind: str, **fields) -> None:
        """Record an event at the vehicle's time (time_boot_ms), for the summary."""
        self.events.append({"t_vehicle_s": self.vehicle.time_boot_ms / 1000.0, "event": kind,
                            **fields})

    def _say(self, text: str, severity: int = MavSeverity.INFO) -> None:
        self.status.offer(text, severity, self.clock())

    def _send(self, msg: Message) -> None:
        try:
            self.conn.send(msg)
        except (LinkError, OSError) as exc:
            log.warning("event=send_failed type=%s error=%r", type(msg).__name__, str(exc))

    # -- link ---------------------------------------------------------------------------------

    def _heartbeats(self) -> None:
        """1 Hz HEARTBEAT until stopped; the first one at once (a udpin peer learns us)."""
        while True:
            try:
                self.conn.send_heartbeat(type=MavType.ONBOARD_CONTROLLER)
            except (LinkError, OSError) as exc:
                log.warning("event=heartbeat_failed error=%r", str(exc))
            if self.stop_requested.wait(1.0):
                return

    def _pump(self, timeout_s: float) -> None:
        """Receive and dispatch what arrives within ``timeout_s`` (then all that is queued).
        In lock-step: answer the step just worked, then dispatch everything up to the next
        LOCKSTEP_STEP, whose time is then the clock's."""
        if self.lockstep is not None:
            self._next_step()
            return
        for msg in self.conn.recv_all(timeout_s):
            self._dispatch(msg)

    def _next_step(self) -> None:
        ls = self.lockstep
        if ls.open is not None and self._step_worked:  # the loop has done this step's work
            ls.finish()  # a plan due at this step was waited for (LockstepWorker.ready)
        while ls.open is None and not self.stop_requested.is_set():
            try:
                self._dispatch(self.conn.recv(0.1))
            except LinkTimeout:
                continue
        # a step received during the start-up exchange is worked like any other
        self._step_worked = ls.open is not None

    def _dispatch(self, msg: Message) -> None:
        if isinstance(msg, LockstepStep):
            if self.lockstep is not None:
                self.lockstep.on_step(msg)
            return
        now = self.clock()
        if isinstance(msg, ThreatReport):
            self._ingest(msg, now)
            return
        if self.vehicle.update(msg, now) and isinstance(msg, GlobalPositionInt):
            self._track_goal_distance()

    def _track_goal_distance(self) -> None:
        """The nearest the vehicle's fixes have come to the goal (what 'reached' is judged by:
        an autopilot reports its last waypoint reached when abeam, however far off)."""
        goal = self.config.goal
        if goal is None or self.origin is None:
            return
        d = float(np.linalg.norm(self.vehicle.local_km(self.origin) - np.array(goal.xyz_km)))
        self.closest_to_goal_km = min(self.closest_to_goal_km, d)

    def _ingest(self, report: ThreatReport, now: float) -> None:
        if self.store is None:
            return  # not started: the sender repeats known threats
        res = self.store.ingest(report, now)
        if res.accepted:
            self.counters.reports_accepted += 1
            if res.change is not None and res.change.value != "unchanged":
                log.info("event=threat change=%s id=%s picture=%d", res.change.value,
                         res.radar_id, res.picture_id)
                self._event("threat_" + res.change.value, radar_id=res.radar_id,
                            picture_id=res.picture_id)
                self._picture_changed = True
        else:
            self.counters.reports_rejected += 1
            log.warning("event=threat_rejected reason=%s detail=%r", res.reason.value,
                        res.detail)
            self._say(f"THREAT rejected: {res.reason.value}", MavSeverity.WARNING)

    def _wait_messages(self, until_s: float, want) -> Message | None:
        """Dispatch everything until ``want(msg)`` holds (returned) or ``until_s`` passes."""
        while self.link_clock() < until_s and not self.stop_requested.is_set():
            try:
                msg = self.conn.recv(min(0.1, max(until_s - self.link_clock(), 0.0)))
            except LinkTimeout:
                continue
            self._dispatch(msg)
            if want(msg):
                return msg
        return None

    # -- start-up steps (the exchange with the vehicle: handshake.py) ---------------------

    def _make_missions_dir(self) -> None:
        """``logs.missions_dir`` is created if missing (the configuration checked that its
        parent exists); a failure stops the start, naming the field."""
        d = self.config.logs.missions_dir
        if d is None:
            return
        try:
            Path(d).mkdir(exist_ok=True)
        except OSError as exc:
            raise StartupError(f"{self.config.source}: logs.missions_dir: cannot create "
                               f"{d} ({exc.strerror or exc})") from exc

    def _mission_client(self) -> MissionClient:
        return MissionClient(self.conn, target_system=self.vehicle.sysid,
                             target_component=self.vehicle.compid,
                             timeouts=self._mission_timeouts())

    def _mission_timeouts(self) -> MissionTimeouts:
        """The mission protocol's timeouts (vehicle seconds) as daemon seconds: divided by the
        vehicle's time scale when its clock runs faster (a simulator's speed-up, whose mission
        timers run on that clock too), never below MIN_LINK_WAIT_S. At x10 a lost datagram
        then costs the vehicle the second of flight it costs a real one, not ten. In
        lock-step (no flight time passes while it waits): LOCKSTEP_LINK_WAIT_S."""
        t, k = self.options.mission_timeouts, self.vehicle.time_scale
        if self.lockstep is not None:
            return replace(t, response_s=min(t.response_s, LOCKSTEP_LINK_WAIT_S),
                           item_s=min(t.item_s, LOCKSTEP_LINK_WAIT_S))
        if k <= 1.0:
            return t
        return replace(t, response_s=max(t.response_s / k, MIN_LINK_WAIT_S),
                       item_s=max(t.item_s / k, MIN_LINK_WAIT_S),
                       operation_s=max(t.operation_s / k, 20.0 * MIN_LINK_WAIT_S))

    @property
    def _home_first(self) -> bool:
        return self.vehicle.flavour == "ardupilot"

    def _load_vehicle_mission(self) -> None:
        """Download the vehicle's mission; a failed download leaves the one known."""
        mission = self.handshake.load_mission(self.origin)
        if mission is not None:
            self.mission = mission

    # -- the cycle ----------------------------------------------------------------------------

    def _cycle(self, now: float) -> None:
        self.counters.cycles += 1
        if not self.vehicle.alive(now):
            if self._was_alive:
                self.counters.vehicle_lost += 1
                log.warning("event=vehicle_lost")
                self._was_alive = False
            self.counters.holds += 1
            self._say("vehicle lost: holding", MavSeverity.WARNING)
            return
        if not self._was_alive:
            log.info("event=vehicle_back")
            self._was_alive = True
        if self.config.goal is None and self.mission is None:
            self._goal_from_a_new_download()
        if self.config.goal is None or not self.vehicle.has_position:
            return
        if self.mission is None or self.mission_dirty:
            self._load_vehicle_mission()
            self.mission_dirty = self.mission is None
        self._collect(now)
        if self._at_goal():
            return
        self._submit(now)

    def _goal_from_a_new_download(self) -> None:
        """No goal and no mission: the start-up download was lost (a lossy link). Download
        again, each cycle until it arrives, and take the goal from its last waypoint."""
        self._load_vehicle_mission()
        if self.mission is None:
            return
        try:
            self.config = self.handshake.resolve_goal(self.config, self.mission, self.origin)
        except StartupError as exc:  # a goal outside the region: told, and still no goal
            log.error("event=goal_rejected detail=%r", str(exc))
            self._say(f"no goal: {exc}"[:50], MavSeverity.ERROR)

    def _can_act(self, now: float) -> bool:
        """A plan result may be judged and uploaded now (what a cycle checks first)."""
        return (self.vehicle.alive(now) and self._was_alive and self.config.goal is not None
                and self.vehicle.has_position and self.mission is not None
                and not self.mission_dirty and not self.goal_reached)

    def _last_seq_reached(self) -> bool:
        """The vehicle reported the known mission's last waypoint reached (it now loiters
        there)."""
        m = self.mission
        return (m is not None and not self.mission_dirty and len(m.waypoints_km) > 0
                and self.vehicle.reached_seq == m.first_seq + len(m.waypoints_km) - 1)

    def _mission_over(self) -> bool:
        """The flown mission is over and the goal was not reached: its last waypoint was
        passed abeam off the goal (a set-current onto it from too close to turn in), and the
        vehicle circles there. Nothing is left of it to keep: any valid route is uploaded."""
        return self._goal_missed_seq is not None and self._last_seq_reached()

    def _at_goal(self) -> bool:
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
            if self._goal_missed_seq != self.vehicle.reached_seq:
                self._goal_missed_seq = self.vehicle.reached_seq
                log.warning("event=goal_missed closest_km=%.3f radius_km=%.3f",
                            self.closest_to_goal_km, self.config.goal.radius_km)
                self._event("goal_missed", closest_km=round(self.closest_to_goal_km, 3))
                self._say("GOAL missed: planning on", MavSeverity.WARNING)
            return False
        self.goal_reached = True
        log.info("event=goal_reached")
        self._event("goal_reached")
        self._say("GOAL reached: planning stopped", MavSeverity.INFO)
        return True

    def _problem(self, now: float):
        speed = self.config.limits.speed_m_s
        picture = self.store.snapshot()
        anchor = self._anchor
        if anchor is not None and anchor[2] == picture.picture_id and self._ahead(anchor[0]):
            start, course = anchor[0], anchor[1]
        else:
            # the swap takes effect when planning (at most the budget) and the upload are
            # done: the result is acted on as soon as it is ready. When the last plan was
            # unfinished, start far enough ahead that the early cycles that follow may resume
            # from here (see _ahead) two or three times
            ahead = self._swap_lead_s() if anchor is None else (
                3.0 * self._slot_s() + self.options.swap_margin_s / self.vehicle.time_scale)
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
        vehicle_s = self.options.swap_margin_s + self._slot_s() * self.vehicle.time_scale
        return along > self.config.limits.speed_m_s * vehicle_s / 1000.0

    def _submit(self, now: float) -> None:
        try:
            problem = self._problem(now)
        except ValueError as exc:
            log.warning("event=no_problem error=%r", str(exc))
            return
        self.worker.submit(PlanRequest.of(problem, request_s=now, cycle=self.counters.cycles,
                                          seed_km=self._flown_route()))
        self.counters.plans_submitted += 1

    def _flown_route(self):
        """The mission being flown as a route: where its current leg began, then the
        waypoints still to fly (None when no mission is known). Offered to the planner
        (``planner.offer``), so a candidate is never worse than flying on."""
        if self.mission is None or self.mission_dirty or self._mission_over():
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
            self._event("planner_restarted", count=n, reason=why)
            self._say(f"PLANNER restarted: {why}", MavSeverity.WARNING)

    def _collect(self, now: float) -> None:
        self._tell_restarts()
        outcome = self.worker.poll()
        if outcome is None:
            return
        self.counters.cycle_ms.append(outcome.elapsed_s * 1000.0)
        verdict = judge(outcome, self.store.picture_id, now, self.config.cycle.period_s * 1.5)
        if outcome.over_budget:
            self._say(f"PLAN over budget {outcome.elapsed_s * 1000:.0f} ms", MavSeverity.NOTICE)
        if verdict is Verdict.APPROXIMATE:
            self.counters.plans_approximate += 1
            p = outcome.request.problem
            self._anchor = (np.array(p.start_km), float(p.start_course_rad), p.picture_id)
            return
        self._anchor = None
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
                self._say("no feasible route: keeping mission", MavSeverity.WARNING)
            else:
                self._say(f"PLAN failed: {detail}"[:50], MavSeverity.WARNING)
            return
        self.counters.plans_usable += 1
        self._consider(outcome, now)

    def _consider(self, outcome, now: float) -> None:
        """Hand a usable result to :func:`.decision.decide`, then carry out its action."""
        result = outcome.result
        problem = outcome.request.problem
        current = (None if self.mission is None or self.mission_dirty or self._mission_over()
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
            self._event("replan", picture_id=problem.picture_id,
                        planning_ms=round(outcome.elapsed_s * 1000.0, 2), **figures)
        # each change of the decision's reason, so a record shows how a picture was answered
        # in the end (an upload the first decision wanted may be postponed, and the flown
        # mission found safe again a cycle later)
        if action.decision_changed:
            self._event("decision", picture_id=problem.picture_id, **figures)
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
            self._event("waited", picture_id=problem.picture_id, **figures)
            return
        if not self._swap_window_open():
            self.counters.uploads_postponed += 1
            return
        if self._swap(action.route_km, a.reason.value):
            self.memory = self.memory.uploaded(action, self.clock())

    def _swap_window_open(self) -> bool:
        """The vehicle is well short of its current target (ArduPilot writes in place)."""
        if self.mission is None or self.mission_dirty or self.vehicle.mission_seq is None:
            return True
        i = self.vehicle.mission_seq - self.mission.first_seq
        if not 0 <= i < len(self.mission.waypoints_km):
            return True
        here = self.vehicle.local_km(self.origin)
        left_km = float(np.linalg.norm((self.mission.waypoints_km[i] - here)[:2]))
        need_km = self.config.limits.speed_m_s * self.options.swap_margin_s / 1000.0
        return left_km > need_km

    def _swap(self, route_km, reason: str) -> bool:
        home = self.vehicle.home
        home_lla = None if home is None else (home.lat_deg, home.lon_deg, home.alt_m)
        # the route's first point (the vehicle's predicted position) is flown to only when it
        # lies well ahead on the vehicle's course (a resumed plan's start): a point just ahead
        # is passed before the upload takes effect (docs/operations.md, "Each cycle"). It is
        # then uploaded as the corner where the planned start turn is anticipated
        route_km = np.asarray(route_km, dtype=float)
        margin_km = self.config.limits.speed_m_s * self.options.swap_margin_s / 1000.0
        here, course = self.vehicle.local_km(self.origin), self.vehicle.course_rad()
        entry = (entry_corner(route_km, here, course, self.config.limits)
                 if start_worth_keeping(route_km[0], here, course, margin_km) else None)
        new = build_mission(route_km, self.origin, self._home_first, home_lla,
                            self.vehicle.sysid, self.vehicle.compid, entry_km=entry,
                            here_km=here)
        t0 = self.clock()

        def first_seq() -> int:  # once the upload is accepted: the vehicle has flown on
            now_km = self.vehicle.predicted_km(self.origin, self.clock(), 0.0,
                                               self.config.limits.speed_m_s)
            return new.first_seq + first_ahead(new.waypoints_km, now_km,
                                               self.vehicle.course_rad())

        failure: SwapError | None = None
        try:
            current_seq = swap_mission(self._mission_client(), new, first_seq,
                                       self._mission_timeouts(),
                                       skip_seq0=self._home_first,
                                       restart_leg=self._home_first)
        except SwapError as exc:
            failure = exc
            current_seq = self._finish_unacknowledged(exc, new, first_seq)
        if current_seq is None:
            self.counters.uploads_failed += 1
            self.mission_dirty = True
            self._record_mission(new.waypoints_km, "failed")
            log.warning("event=upload_failed step=%s detail=%r", failure.step, failure.detail)
            self._event("upload_failed", step=failure.step, detail=failure.detail)
            self._say(f"UPLOAD failed at {failure.step}: retrying", MavSeverity.ERROR)
            return False
        self.mission = new
        self.mission_dirty = False
        self.vehicle.mission_seq = current_seq
        self.vehicle.reached_seq = None  # a seq of the mission replaced
        self._goal_missed_seq = None
        self.counters.uploads_ok += 1
        log.info("event=upload_ok reason=%s waypoints=%d seconds=%.3f", reason,
                 len(new.waypoints_km), self.clock() - t0)
        self._event("upload_ok", reason=reason, picture_id=self.store.picture_id,
                    waypoints=len(new.waypoints_km))
        self._say(f"NEW ROUTE {len(new.waypoints_km)} wp ({reason})", MavSeverity.INFO)
        self._record_mission(new.waypoints_km, "ok")
        return True

    def _finish_unacknowledged(self, exc: SwapError, new: VehicleMission,
                               first_seq) -> int | None:
        """An upload that timed out may still have been accepted: the vehicle's final ACK was
        lost, and a vehicle does not ACK a repeated last item again. When the mission
        downloaded now is the one sent, the swap is finished (current item set, confirmed)
        and its seq returned; None when it is not (or the link fails again)."""
        if exc.step != "upload" or not isinstance(exc.__cause__, MissionTimeout):
            return None
        client = self._mission_client()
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


def _finite(v: float) -> float | None:
    """A figure for the JSON summary: rounded, None for NaN (not computed)."""
    return round(float(v), 4) if math.isfinite(v) else None


def _km(points) -> str:
    """Points (km) for a log line: ``x,y,z;x,y,z`` to 10 m."""
    return ";".join(",".join(f"{v:.2f}" for v in p) for p in np.asarray(points).reshape(-1, 3))


def _peak_rss_mb() -> float | None:
    """This process's peak resident memory, MiB (None where the OS does not tell)."""
    try:
        import resource
    except ImportError:  # not on this platform
        return None
    kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    return round(kib / 1024.0, 1)
