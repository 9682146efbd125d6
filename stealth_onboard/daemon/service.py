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
The main loop pumps the link and says when a cycle runs; the cycle itself is
:class:`.cycle.Cycle`: snapshot the vehicle state and the threat picture; collect the
worker's last result (dropped if stale, approximate or failed); hand a usable one to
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
from ..link.mission_client import MissionClient, MissionTimeouts
from .config import DaemonConfig
from .cycle import EARLY_CYCLE_S, Cycle, CyclePorts
from .decision import DecisionMemory
from .handshake import Handshake, StartupError
from .lockstep import LockstepWorker
from .planner_process import PlannerProcessError, make_worker, warm_up_kernel
from .status import StatusReporter
from .threat_store import ThreatStore
from .vehicle import VehicleView

log = logging.getLogger(__name__)

__all__ = ["Counters", "Daemon", "DaemonOptions", "StartupError"]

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


def _on_cycle(name: str) -> property:
    """An attribute of the daemon that is its cycle's."""
    return property(lambda self: getattr(self.cycle, name),
                    lambda self, value: setattr(self.cycle, name, value))


class Daemon:
    """The replanning service (see the module docstring)."""

    # the cycle's state, read and set through the service (start-up fills it in)
    config = _on_cycle("config")
    origin = _on_cycle("origin")
    store = _on_cycle("store")
    worker = _on_cycle("worker")
    mission = _on_cycle("mission")
    mission_dirty = _on_cycle("mission_dirty")
    memory = _on_cycle("memory")
    goal_reached = _on_cycle("goal_reached")

    def __init__(self, config: DaemonConfig, options: DaemonOptions | None = None,
                 planner=None, clock=MONOTONIC.now):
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
        self.bank_limit_deg: float | None = None  # the autopilot's bank limit, deg
        self.cruise_speed_m_s: float | None = None  # the autopilot's cruise speed, m/s
        self.configured_limits = config.limits  # what the planner is given: see startup
        self._hb_thread: threading.Thread | None = None
        self._last_cycle_s = -math.inf
        self._picture_changed = False  # a report changed the picture since the last cycle
        # the cycle's view of the service: looked up at each call (a test may stand in)
        ports = CyclePorts(clock=lambda: self.clock(), say=self._say, event=self._event,
                           mission_client=lambda: self._mission_client(),
                           mission_timeouts=lambda: self._mission_timeouts(),
                           load_mission=lambda origin: self.handshake.load_mission(origin),
                           resolve_goal=lambda *a: self.handshake.resolve_goal(*a))
        self.cycle = Cycle(config, ports, self.vehicle, self.counters,
                           self.options.swap_margin_s, origin=config.origin)
        self.handshake = Handshake(self.options, self.vehicle, clock=lambda: self.link_clock(),
                                   send=self._send, say=self._say, event=self._event,
                                   wait_messages=self._wait_messages,
                                   mission_client=self._mission_client)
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
        self.cycle.was_alive = True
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
        self.cycle.load_vehicle_mission()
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

    def main_loop(self) -> None:
        period = self.config.cycle.period_s
        while not self.stop_requested.is_set():
            self._pump(0.02)
            now = self.clock()
            # a finished plan is acted on at once, not at the next tick
            if self.worker is not None and self.worker.ready() and self.cycle.can_act(now):
                self.cycle.collect(now)
            # a changed threat picture, a plan left unfinished, or an unsafe flown mission
            # without a better route yet starts the next cycle at once (at most every
            # EARLY_CYCLE_S), each with its own budget
            early = ((self._picture_changed or self.cycle.wants_early())
                     and now - self._last_cycle_s >= EARLY_CYCLE_S)
            if early or now - self._last_cycle_s >= period:
                self._last_cycle_s = now
                self._picture_changed = False
                self.cycle.run(now)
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
            self.cycle.track_goal_distance()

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


def _peak_rss_mb() -> float | None:
    """This process's peak resident memory, MiB (None where the OS does not tell)."""
    try:
        import resource
    except ImportError:  # not on this platform
        return None
    kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    return round(kib / 1024.0, 1)
