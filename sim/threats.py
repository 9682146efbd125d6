"""The threat emitter: a scenario's radars as THREAT_REPORT messages (private dialect, id 62000).

:class:`ThreatEmitter` is the logic (pure, clocked from outside); :func:`run_emitter` the
process ``python -m sim threats``.

What is sent (to the companion computer, on ``--connect``):

- **Known threats** at sim t = 0, then restated every ``known_period_s`` (default 10 s, sim
  time; ``known_repeats`` restatements, default unlimited), kind ``THREAT_KIND_KNOWN``.
- **Pop-ups** once their trigger fires, kind ``THREAT_KIND_POPUP``, then restated like the
  known ones. A trigger fires at ``at_time_s`` (sim time) or when the vehicle comes within
  ``within_range_km`` slant range, whichever is first (:class:`stealth_onboard.scenario.Trigger`).
- ``seq``: one counter per emitter, +1 for every report sent, as the dialect asks ("a receiver
  drops reports with a seq not greater than the last one seen for that threat_id"); a
  restatement is therefore a newer report with the same content.
- ``threat_id`` is the threat's 1-based position in the scenario's ``threats`` list, ``name``
  its scenario id (up to 16 characters); ``time_observed_usec`` the UNIX time stamp of the sim
  time it fired (``t0_unix + t_sim``); position: the scenario's local km converted to WGS84 from
  the scenario origin (:mod:`stealth_onboard.geo`), altitude AMSL.

Vehicle position (for range triggers): the emitter reads GLOBAL_POSITION_INT from the vehicle on
a second link, ``--vehicle URL`` (give the vehicle one more ``--connect``), and also uses any
GLOBAL_POSITION_INT of the vehicle's system id arriving on ``--connect``. Without positions a
range trigger never fires (time triggers still do).

Clock: with ``--t0-unix`` the emitter runs its own :class:`~sim.clock.SimClock` with that epoch
and ``--speedup`` (start the vehicle with the same two options: both agree on sim time).
Without ``--t0-unix`` but with ``--vehicle``, it follows the vehicle's ``time_boot_ms`` (a
:class:`~sim.clock.FollowClock`, which waits for the first telemetry), minus ``--t0-boot-s``
(an autopilot that boots on the ground long before the scenario starts: ArduPlane SITL).
With neither, sim t = 0 is the emitter's start.
"""

from __future__ import annotations

import logging
import math
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from sim.clock import Clock, FollowClock, SimClock
from stealth_onboard.geo import enu_km_to_geodetic, geodetic_to_enu_km
from stealth_onboard.link.messages import (
    GlobalPositionInt,
    MavAutopilot,
    MavState,
    MavType,
    ThreatKind,
    ThreatReport,
)
from stealth_onboard.scenario import Scenario, Threat

log = logging.getLogger(__name__)


@dataclass
class _ThreatState:
    threat: Threat
    threat_id: int
    fired_at_s: float | None = None  # sim time it became active (0 for known)
    last_sent_s: float = -math.inf
    sent: int = 0


@dataclass
class ThreatEmitter:
    """Which THREAT_REPORTs are due, given the sim time and the vehicle's position."""

    scenario: Scenario
    unix_of: Callable[[float], float] = field(default=lambda t: t)  # sim time -> UNIX s
    known_period_s: float = 10.0
    known_repeats: int | None = None  # restatements after the first report, None: forever
    first_seq: int = 1
    # sensor noise: each threat's reported position is off its true one by a fixed
    # horizontal offset drawn once per threat, N(0, position_noise_m) east and north, from
    # ``seed`` (restatements repeat it: the picture does not churn)
    position_noise_m: float = 0.0
    seed: int = 0
    _threats: list[_ThreatState] = field(init=False)
    _seq: int = field(init=False)
    vehicle_km: tuple[float, float, float] | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        self._threats = [_ThreatState(t, i + 1, None if t.popup else 0.0)
                         for i, t in enumerate(self.scenario.threats)]
        self._seq = self.first_seq
        rng = np.random.default_rng(self.seed)
        self._offset_km = rng.normal(0.0, self.position_noise_m / 1000.0,
                                     (len(self._threats), 2))

    def observe_vehicle_km(self, xyz_km: tuple[float, float, float]) -> None:
        self.vehicle_km = tuple(float(v) for v in xyz_km)

    def observe_vehicle_geodetic(self, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        """A GLOBAL_POSITION_INT position (alt AMSL)."""
        self.observe_vehicle_km(geodetic_to_enu_km(lat_deg, lon_deg, alt_m,
                                                   self.scenario.origin))

    def fired(self) -> dict[str, float]:
        """Scenario threat id -> sim time it became active, for those active so far."""
        return {s.threat.id: s.fired_at_s for s in self._threats if s.fired_at_s is not None}

    def known_now(self) -> list[ThreatReport]:
        """Every known threat again (before the mission starts, for receivers that come up
        late); counts as their first report, so restatements go on from sim t = 0."""
        return [self._report(s, 0.0) for s in self._threats if not s.threat.popup]

    def due(self, t_s: float) -> list[ThreatReport]:
        """The reports to send at sim time ``t_s`` (triggers checked first)."""
        out = []
        for s in self._threats:
            if s.fired_at_s is None:
                self._check_trigger(s, t_s)
            if s.fired_at_s is None or s.fired_at_s > t_s:
                continue
            if s.sent and (t_s - s.last_sent_s < self.known_period_s or (
                    self.known_repeats is not None and s.sent > self.known_repeats)):
                continue
            out.append(self._report(s, t_s))
        return out

    def _check_trigger(self, s: _ThreatState, t_s: float) -> None:
        trig = s.threat.trigger
        if trig is None:
            s.fired_at_s = 0.0
            return
        if trig.at_time_s is not None and t_s >= trig.at_time_s:
            s.fired_at_s = float(trig.at_time_s)
            log.info("pop-up %s: time trigger at %.1f s", s.threat.id, trig.at_time_s)
        if trig.within_range_km is not None and self.vehicle_km is not None:
            th = s.threat
            d = math.dist(self.vehicle_km, (th.x_km, th.y_km, th.z_km))
            if d <= trig.within_range_km and s.fired_at_s is None:
                s.fired_at_s = t_s
                log.info("pop-up %s: range trigger at %.1f s (%.2f km)", th.id, t_s, d)

    def _report(self, s: _ThreatState, t_s: float) -> ThreatReport:
        th = s.threat
        dx, dy = self._offset_km[s.threat_id - 1]
        lat, lon, alt = enu_km_to_geodetic(th.x_km + dx, th.y_km + dy, th.z_km,
                                           self.scenario.origin)
        seq, self._seq = self._seq, self._seq + 1
        s.sent += 1
        s.last_sent_s = t_s
        return ThreatReport(
            threat_id=s.threat_id, seq=seq,
            time_observed_usec=int(self.unix_of(s.fired_at_s) * 1e6),
            lat_deg=lat, lon_deg=lon, alt_m=alt, c1=th.c1, c2_per_m2=th.c2,
            kind=ThreatKind.POPUP if th.popup else ThreatKind.KNOWN,
            radius_m=_r50_m(th), name=th.id[:16])


def _r50_m(th: Threat, sigma_m2: float = 1.0) -> float:
    """Range where P_t = 0.5 against ``sigma_m2`` (eq. 7: c2 R^4 / sigma = 1), m."""
    return (sigma_m2 / th.c2) ** 0.25 if th.c2 > 0 else 0.0


@dataclass(frozen=True)
class EmitterConfig:
    scenario: Scenario
    connect: str
    vehicle: str | None = None
    speedup: float = 1.0
    t0_unix: float | None = None
    system_id: int = 200
    component_id: int = 158  # MAV_COMP_ID_PERIPHERAL
    vehicle_system_id: int = 1
    known_period_s: float = 10.0
    known_repeats: int | None = None
    duration_s: float | None = None
    signing: object | None = None  # link.signing.SigningConfig: sign every report
    t0_boot_s: float = 0.0  # following the vehicle: its time_boot of sim t = 0 (s)
    lockstep: bool = False  # the clock is the vehicle's LOCKSTEP_STEP on --vehicle
    position_noise_m: float = 0.0  # ThreatEmitter.position_noise_m
    seed: int = 0  # of every random choice (the sensor noise)


def run_emitter(config: EmitterConfig, stop: threading.Event | None = None) -> int:
    from stealth_onboard.link.connection import Connection, HeartbeatSender

    stop = stop or threading.Event()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: stop.set())
    follow = config.t0_unix is None and config.vehicle is not None
    clock: Clock = FollowClock(config.speedup) if follow else SimClock(config.speedup,
                                                                         config.t0_unix)
    emitter = ThreatEmitter(config.scenario, unix_of=clock.unix_s,
                            known_period_s=config.known_period_s,
                            known_repeats=config.known_repeats,
                            position_noise_m=config.position_noise_m, seed=config.seed)
    out = Connection(config.connect, source_system=config.system_id,
                     source_component=config.component_id, signing=config.signing)
    links = [out]
    if config.vehicle is not None:
        links.append(Connection(config.vehicle, source_system=config.system_id,
                                source_component=config.component_id, signing=config.signing))
    beats = [HeartbeatSender(c, period_s=1.0) for c in links]
    for b in beats:
        b.update(type=MavType.GENERIC, autopilot=MavAutopilot.INVALID,
                 system_status=MavState.ACTIVE)
    log.info("threat emitter: %d threats to %s, clock %s", len(config.scenario.threats),
             config.connect, "following the vehicle" if follow else f"x{config.speedup:g}")
    if config.lockstep:
        if config.vehicle is None:
            raise ValueError("--lockstep needs --vehicle (the steps come from the vehicle)")
        try:
            return _lockstep_loop(config, stop, emitter, out, links, beats)
        finally:
            for c in links:
                c.close()
    next_known = 0.0
    try:
        while not stop.is_set():
            for b in beats:
                b.tick()
            for c in links:
                for m in c.poll():
                    if isinstance(m, GlobalPositionInt) and \
                            m.src_system == config.vehicle_system_id:
                        emitter.observe_vehicle_geodetic(m.lat_deg, m.lon_deg, m.alt_m)
                        if follow:
                            clock.observe(m.time_boot_ms / 1000.0 - config.t0_boot_s)
            if follow and not clock.synced:
                time.sleep(0.01)  # wall: polling for the first telemetry
                continue
            now = clock.now()
            # Known threats are known before the mission starts: before sim t = 0 they are
            # sent every wall second (a receiver may come up late); pop-ups only from their
            # triggers on.
            if now < 0:
                if time.monotonic() >= next_known:  # wall: a receiver not up yet
                    next_known = time.monotonic() + 1.0  # wall: (see above)
                    for r in emitter.known_now():
                        out.send(r)
            elif now >= 0:
                for r in emitter.due(now):
                    log.info("THREAT_REPORT %s id %d seq %d kind %s", r.name, r.threat_id,
                             r.seq, r.kind.name)
                    out.send(r)
            if config.duration_s is not None and now >= config.duration_s:
                break
            time.sleep(0.005)  # wall: the loop's pause between polls
    finally:
        for c in links:
            c.close()
    return 0


def _lockstep_loop(config: EmitterConfig, stop: threading.Event, emitter: ThreatEmitter,
                   out, links, beats) -> int:
    """The emitter on the vehicle's lock-step clock: at each LOCKSTEP_STEP (on the vehicle
    link) the reports due at its time are sent, then LOCKSTEP_DONE; known threats before
    t = 0 every simulation second. The vehicle's positions for range triggers arrive on the
    same link before the step they belong to."""
    from stealth_onboard.clock import SteppedClock
    from stealth_onboard.link.errors import LinkTimeout
    from stealth_onboard.link.lockstep import LockstepParticipant
    from stealth_onboard.link.messages import LockstepStep

    vlink = links[1]
    clock = SteppedClock()
    step = LockstepParticipant(clock, vlink.send)
    next_known = -math.inf

    def take(m) -> None:
        if isinstance(m, LockstepStep):
            if m.src_system == config.vehicle_system_id:
                step.on_step(m)
        elif isinstance(m, GlobalPositionInt) and m.src_system == config.vehicle_system_id:
            emitter.observe_vehicle_geodetic(m.lat_deg, m.lon_deg, m.alt_m)

    while not stop.is_set():
        for b in beats:
            b.tick()  # link keep-alive (udpin peers learn us), wall time
        for m in out.poll():
            take(m)
        try:
            take(vlink.recv(0.1))
        except LinkTimeout:
            continue
        for m in vlink.poll():
            take(m)
        if step.open is None:
            continue
        now = clock.now()
        if now < 0:
            if now >= next_known:
                next_known = now + 1.0
                for r in emitter.known_now():
                    out.send(r)
        else:
            for r in emitter.due(now):
                log.info("THREAT_REPORT %s id %d seq %d kind %s t %.2f", r.name, r.threat_id,
                         r.seq, r.kind.name, now)
                out.send(r)
        step.finish()
        if config.duration_s is not None and now >= config.duration_s:
            break
    return 0
