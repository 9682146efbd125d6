"""SITL replay of a scenario: the vehicle, the threat emitter and the daemon as separate
processes talking MAVLink over 127.0.0.1, flown to the goal and reported.

Topology (every port a free one on 127.0.0.1)::

    vehicle --udpout--> daemon (udpin D)     <--udpout-- threat emitter
    vehicle --udpout--> replay monitor (udpin M)       (GLOBAL_POSITION_INT, ATTITUDE, ...)
    vehicle --udpout--> emitter's vehicle link (udpin E)  (for range triggers)

Optionally a :mod:`sim.relay` sits between the vehicle and the daemon (lossy links) and the
link is signed. The vehicle starts airborne at the scenario's start holding the operator's
mission (a straight line from start to goal); the daemon takes its goal from that mission.
The flown track is the monitor's GLOBAL_POSITION_INT and ATTITUDE, on the vehicle's clock.

Two clocks (``ReplayOptions.clock``, docs/sim.md "Lock-step replay"):

- ``lockstep`` (the default): the vehicle owns the simulation clock and advances it in
  steps of ``lockstep_step_s``; at each step the daemon, the emitter and the monitor answer
  LOCKSTEP_STEP with LOCKSTEP_DONE before it moves on (the daemon once its planner has
  answered; a plan comes due its budget of simulation time after its request, its planner
  stopped by a work budget). The replay runs as fast as the machine allows and gives the
  same report on any machine, at any load and speed-up, for one seed.
- ``realtime``: every process runs on wall time x ``speedup`` (ArduPlane SITL always).

Wall-time figures (the cycles' planning times, the speed-up asked, the files) are under
``"wall"`` in the report's JSON: they are what may differ between two runs of one seed.
"""

from __future__ import annotations

import json
import logging
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import yaml

from stealth_onboard.analysis.evaluate import evaluate_track
from stealth_onboard.clock import MONOTONIC, unix_s, wall_s
from stealth_onboard.geo import geodetic_to_enu_km
from stealth_onboard.link.errors import LinkTimeout
from stealth_onboard.link.messages import Attitude, GlobalPositionInt
from stealth_onboard.physics.detection import HIGH_DETECTION
from stealth_onboard.physics.kinematics import wrap_pi
from stealth_onboard.physics.limits import VehicleLimits, check_track
from stealth_onboard.physics.trajectory import Track
from stealth_onboard.scenario import Scenario, load_scenario

log = logging.getLogger(__name__)

TELEMETRY_TOL_DEG = 0.01
"""Limits are judged on float32 telemetry: within this of a limit counts as on it."""
TELEMETRY_TOL_KM = 0.055
"""... and the region's bounds on the flown positions: the guidance's documented tracking bound
on a straight leg (55 m, docs/sim.md), since a route may run along the region's edge."""


REFERENCE_WORK_UNITS_PER_MS = 2500.0
"""Work units (P_Net point-radar pairs) per ms of planning the lock-step replay's work budget
is stated for: ``stealth-onboard calibrate`` on the 2-core machine these replays were
measured on gave 2000-2800 (median, under other sessions' load)."""
LOCKSTEP_DEADLINE_FRACTION = 0.7
"""The share of ``budget_ms`` the lock-step planner's work budget is (the daemon's default
``cycle.deadline_fraction``): the same work as the real-time planner does on that machine."""
WALL_KEYS = ("cycle_ms", "over_budget_cycles", "speedup", "tlog", "workdir", "elapsed_s",
             "lockstep_steps")
"""Report fields that are wall time by nature: under ``"wall"`` in :meth:`ReplayReport.to_dict`."""


def _flight_over(flown, p_km, t_s: float, goal_km, radius_km: float, limit_s: float,
                 say) -> bool:
    """The flight is over at this fix: the goal reached (marked on ``flown``), or the time
    limit passed (told)."""
    if float(np.linalg.norm(np.asarray(p_km) - goal_km)) <= radius_km:
        flown.reached_goal = True
        return True
    if t_s > limit_s:
        say(f"time limit {limit_s:.0f} s of flight reached")
        return True
    return False


def _progress(t_s: float, p_km, goal_km) -> str:
    dist = float(np.linalg.norm(np.asarray(p_km) - goal_km))
    return (f"  t = {t_s:6.1f} s  at ({p_km[0]:6.2f}, {p_km[1]:6.2f}, {p_km[2]:5.2f}) km, "
            f"{dist:5.2f} km to the goal")


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass(frozen=True)
class ReplayOptions:
    speedup: float | None = None  # None: 4 for the built-in vehicle, the airframe's for SITL
    flavour: str = "ardupilot"
    tlog: Path | None = None
    signing_key: Path | None = None  # sign the vehicle-daemon link with this key file
    loss: float = 0.0  # share of packets the relay drops / duplicates / reorders (each)
    seed: int = 0
    time_limit_factor: float = 3.0  # give up after this many straight-line flight times
    budget_ms: float = 200.0
    workdir: Path | None = None  # keep the processes' logs and files here
    planner: str = "improved-astar"  # the daemon's planner.name (one of registry.ALGORITHMS)
    planner_weights: dict | None = None  # the daemon's planner.weights (eq. 18 cost weights)
    planner_isolation: str = "process"  # the daemon's planner.isolation: process | thread
    startup_s: float = 10.0  # wall s before the vehicle clock starts: the daemon starts, hears
    # the known threats and plans its first route meanwhile, as before a real mission)
    autopilot: str = "sim"  # "sim": the built-in vehicle; "ardupilot": ArduPlane SITL
    ardupilot_bin: Path | None = None  # None: sim.ardupilot.resolve_binary's default
    airframe: str | None = None  # ArduPlane model; None: chosen for the scenario's speed
    roll_margin_deg: float | None = None  # ArduPlane's bank limit below the scenario's
    clock: str = "lockstep"  # lockstep | realtime (ArduPlane: realtime always)
    work_units_per_ms: float = REFERENCE_WORK_UNITS_PER_MS  # the stated machine's rate
    budget_work: float | None = None  # None: deadline_fraction x budget_ms x units/ms
    lockstep_step_s: float = 0.1  # simulation seconds per lock-step step
    noise_m: float = 0.0  # sensor noise of the threat reports (sim.threats), m, seeded


@dataclass
class ReplayReport:
    scenario: str
    reached_goal: bool
    flown_distance_km: float
    p_h: float
    replans: int
    uploads_ok: int
    uploads_failed: int
    cycle_ms: dict
    budget_ms: float
    over_budget_cycles: int
    violations: list
    flight_time_s: float = 0.0
    popups: list = field(default_factory=list)  # per pop-up: trigger time, uploads after it
    daemon_exit_code: int | None = None
    speedup: float = 1.0
    flavour: str = "ardupilot"
    tlog: str | None = None
    reports_rejected: int = 0
    workdir: str = ""
    autopilot: str = "sim"
    max_roll_deg: float = 0.0  # the largest |roll| in ATTITUDE from t = 0 on
    airframe: dict | None = None  # ArduPlane: model, speeds, limits, time scale, speed-up
    clock: str = "realtime"  # lockstep | realtime: which ran
    seed: int = 0
    budget_work: float | None = None  # the planner's work budget per cycle (lock-step)
    work_units_per_ms: float | None = None  # ... stated for a machine of this rate
    lockstep_steps: int | None = None  # steps the daemon answered (the last one or two
    # depend on when it is stopped: wall)
    elapsed_s: float = 0.0  # wall seconds the replay took
    planner: str = "improved-astar"  # the daemon's planner.name: which planner flew
    track: Track | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        """The report as JSON: wall-time fields (:data:`WALL_KEYS`) under ``"wall"``."""
        d = {k: v for k, v in self.__dict__.items() if k != "track"}
        d["wall"] = {k: d.pop(k) for k in WALL_KEYS}
        return d


def lockstep_work(opts: ReplayOptions) -> float:
    """The lock-step planner's work budget per cycle: the given one, else what the real-time
    planner does in its deadline on the machine of ``work_units_per_ms``."""
    if opts.budget_work is not None:
        return float(opts.budget_work)
    return float(round(LOCKSTEP_DEADLINE_FRACTION * opts.budget_ms * opts.work_units_per_ms))


def daemon_config_for(sc: Scenario, port: int, opts: ReplayOptions, workdir: Path,
                      limits: VehicleLimits | None = None, lockstep: bool = False) -> Path:
    """Write the daemon configuration of a replay of ``sc`` (listening on ``port``), planning
    with ``limits`` (default the scenario's); ``lockstep``: the cycle's budget is
    :func:`lockstep_work` (else ``opts.budget_ms`` of wall time)."""
    r = sc.region
    lim = limits or sc.limits
    rcs = sc.rcs.describe()
    rcs_block = ({"model": "ellipsoid", "a_m": rcs["a"], "b_m": rcs["b"], "c_m": rcs["c"]}
                 if rcs["model"] == "ellipsoid" else
                 {"model": "constant", "sigma_m2": rcs["sigma_m2"]}
                 if rcs["model"] == "constant" else {"model": "table", "file": rcs["source"]})
    fusion = sc.fusion.describe()
    cfg = {
        "link": {"url": f"udpin:127.0.0.1:{port}", "sysid": 1, "compid": 195},
        "cycle": ({"rate_hz": 1.0, "budget_work": lockstep_work(opts),
                   "work_units_per_ms": opts.work_units_per_ms} if lockstep
                  else {"rate_hz": 1.0, "budget_ms": opts.budget_ms}),
        "vehicle": {"speed_km_h": lim.speed_m_s * 3.6,
                    "max_heading_change_deg": lim.max_heading_change_deg,
                    "max_pitch_deg": lim.max_pitch_deg,
                    "max_roll_deg": lim.max_roll_deg},
        "region": {"x_km": list(r.x_km), "y_km": list(r.y_km), "z_km": list(r.z_km)},
        "origin": {"lat_deg": sc.origin.lat_deg, "lon_deg": sc.origin.lon_deg,
                   "alt_m": sc.origin.alt_m},
        "rcs": rcs_block,
        "detection": {"scans": sc.scans, "fusion": {
            "k0": fusion["k0"], "k0_factor": fusion["factor"], "k0_rounding": fusion["rounding"]}},
        "bank_limit": {"policy": "set",
                       "param": "ROLL_LIMIT_DEG" if opts.flavour == "ardupilot" else "FW_R_LIM"},
        "logs": {"tlog": str(opts.tlog) if opts.tlog else None,
                 "missions_dir": str(workdir / "missions")},
    }
    cfg["planner"] = {"name": opts.planner, "isolation": opts.planner_isolation}
    if opts.planner_weights:
        cfg["planner"]["weights"] = dict(opts.planner_weights)
    if opts.signing_key is not None:
        cfg["link"]["signing"] = {"key_file": str(opts.signing_key), "link_id": 1}
    (workdir / "missions").mkdir(exist_ok=True)
    path = workdir / "daemon.yaml"
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return path


class _Procs:
    """Child processes, stopped (SIGTERM, then SIGKILL) in reverse order."""

    def __init__(self):
        self.items: list[tuple[str, subprocess.Popen]] = []

    def start(self, name: str, argv: list[str], log_path: Path) -> subprocess.Popen:
        fh = open(log_path, "w")  # noqa: SIM115 - closed with the process
        # one hash seed: nothing in a replay may depend on the order of a set of strings
        env = dict(os.environ, PYTHONUNBUFFERED="1", PYTHONHASHSEED="0")
        p = subprocess.Popen(argv, stdout=fh, stderr=subprocess.STDOUT, env=env,
                             start_new_session=True)
        p._log_fh = fh  # type: ignore[attr-defined]
        self.items.append((name, p))
        return p

    def stop(self, name: str, timeout_s: float = 10.0) -> int | None:
        for n, p in self.items:
            if n == name and p.poll() is None:
                p.send_signal(signal.SIGTERM)
                try:
                    return p.wait(timeout_s)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(5)
                    return None
            if n == name:
                return p.returncode
        return None

    def stop_all(self) -> None:
        for name, _ in reversed(self.items):
            self.stop(name, 5.0)
        for _, p in self.items:
            p._log_fh.close()  # type: ignore[attr-defined]

    def dead(self) -> list[str]:
        return [n for n, p in self.items if p.poll() is not None]


def _sigterm_raises():
    """In the main thread, make SIGTERM raise SystemExit (so ``finally`` blocks run) and
    return the handler it replaces; elsewhere (signals go to the main thread) None."""
    if threading.current_thread() is not threading.main_thread():
        return None

    def _exit(signum, _frame):
        raise SystemExit(128 + signum)

    return signal.signal(signal.SIGTERM, _exit)


def _decision(event: dict | None) -> dict | None:
    """A daemon decision event as the report gives it."""
    if event is None:
        return None
    return {k: event.get(k) for k in ("t_vehicle_s", "decision", "current_peak",
                                      "candidate_peak")}


def _compile_kernels(say: Callable[[str], None]) -> None:
    """Compile the planners' numba kernels into numba's on-disk cache here, before any clock
    starts: the daemon and its planner process then load them in about a second. Otherwise
    a fresh checkout's first real-time replay flies its first minute (the compilation) with
    no daemon in charge."""
    from stealth_onboard.daemon.planner_process import warm_up_kernel
    from stealth_onboard.planning import registry  # noqa: F401  (registers their kernels)

    took = warm_up_kernel()
    if took > 2.0:
        say(f"compiled the planning kernels in {took:.0f} s (cached for later runs)")


def replay(scenario_path: str | Path, options: ReplayOptions | None = None,
           progress: Callable[[str], None] | None = None) -> ReplayReport:
    """Fly ``scenario_path`` in SITL with the daemon replanning; see the module docstring."""
    from stealth_onboard.link.connection import Connection
    from stealth_onboard.link.signing import SigningConfig

    opts = options or ReplayOptions()
    say = progress or (lambda _msg: None)
    if opts.clock not in ("lockstep", "realtime"):
        raise ValueError(f"unknown clock {opts.clock!r}: lockstep or realtime")
    _compile_kernels(say)
    if opts.autopilot == "ardupilot":  # ArduPlane SITL keeps its own (real-time) clock
        return _replay_ardupilot(scenario_path, replace(opts, clock="realtime"), say)
    if opts.autopilot != "sim":
        raise ValueError(f"unknown autopilot {opts.autopilot!r}: sim or ardupilot")
    if opts.speedup is None:
        opts = replace(opts, speedup=4.0)
    lockstep = opts.clock == "lockstep"
    started = wall_s()
    sc = load_scenario(scenario_path)
    workdir = Path(opts.workdir or tempfile.mkdtemp(prefix="stealth-replay-"))
    workdir.mkdir(parents=True, exist_ok=True)
    p_daemon, p_monitor, p_emit_vehicle = free_udp_port(), free_udp_port(), free_udp_port()
    p_vehicle_side = p_daemon
    procs = _Procs()
    py = sys.executable
    t0_unix = unix_s() + opts.startup_s  # stamps only (HOME_POSITION, THREAT_REPORT)
    straight_s = float(np.linalg.norm(np.subtract(sc.goal_km, sc.start_km))) * 1000.0 / \
        sc.limits.speed_m_s
    limit_s = opts.time_limit_factor * straight_s + 60.0
    cfg_path = daemon_config_for(sc, p_daemon, opts, workdir, lockstep=lockstep)
    summary_path = workdir / "daemon-summary.json"
    mission_log = workdir / "vehicle-missions.jsonl"
    common = ["--scenario", str(scenario_path), "--speedup",
              "1" if lockstep else f"{opts.speedup:g}", "--t0-unix", f"{t0_unix:.6f}"]
    # lock-step: the vehicle steps the daemon (its link 0), the emitter (2), the monitor (1),
    # from startup_s before t = 0 (frozen at the start while the daemon plans its first route)
    vehicle_lockstep = (["--lockstep", "0", "--lockstep", "2", "--lockstep", "1",
                         "--lockstep-start", f"{-opts.startup_s:g}",
                         "--lockstep-step", f"{opts.lockstep_step_s:g}"] if lockstep else [])
    noise = ["--seed", str(opts.seed), "--position-noise-m", f"{opts.noise_m:g}"]
    previous = _sigterm_raises()  # the children run in their own sessions: a SIGTERM to us
    try:                          # must still reach the finally that stops them
        if opts.loss > 0:
            p_vehicle_side = free_udp_port()
            procs.start("relay", [py, "-m", "sim", "relay", "--listen", str(p_vehicle_side),
                                  "--to", str(p_daemon), "--loss", f"{opts.loss:g}",
                                  "--seed", str(opts.seed)], workdir / "relay.log")
        signing_args = (["--signing-key", str(opts.signing_key)] if opts.signing_key else [])
        procs.start("vehicle", [py, "-m", "sim", "vehicle", *common, "--flavour", opts.flavour,
                                "--connect", f"udpout:127.0.0.1:{p_vehicle_side}",
                                "--connect", f"udpout:127.0.0.1:{p_monitor}",
                                "--connect", f"udpout:127.0.0.1:{p_emit_vehicle}",
                                "--initial-mission", "straight", "--mission-log",
                                str(mission_log), *signing_args, *vehicle_lockstep],
                    workdir / "vehicle.log")
        procs.start("threats", [py, "-m", "sim", "threats", *common,
                                "--connect", f"udpout:127.0.0.1:{p_daemon}",
                                "--vehicle", f"udpin:127.0.0.1:{p_emit_vehicle}",
                                *signing_args, *noise, *(["--lockstep"] if lockstep else [])],
                    workdir / "threats.log")
        procs.start("daemon", [py, "-m", "stealth_onboard.cli", "-v", "run", "--config",
                               str(cfg_path), "--summary", str(summary_path),
                               *(["--lockstep"] if lockstep else [])],
                    workdir / "daemon.log")
        say(f"replay {sc.name}: {'lock-step' if lockstep else f'x{opts.speedup:g}'}, "
            f"{opts.flavour}, logs in {workdir}")
        signing = (SigningConfig.from_key_file(opts.signing_key, link_id=9)
                   if opts.signing_key else None)
        track = _monitor(sc, Connection(f"udpin:127.0.0.1:{p_monitor}", source_system=250,
                                        source_component=190, signing=signing),
                         limit_s, procs, say, lockstep)
        code = procs.stop("daemon", 15.0)
    finally:
        procs.stop_all()
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    report = _report(sc, track, summary, code, opts, workdir)
    report.elapsed_s = wall_s() - started
    return report


@dataclass
class _Flown:
    t_s: list = field(default_factory=list)
    xyz: list = field(default_factory=list)
    course: list = field(default_factory=list)
    att_t: list = field(default_factory=list)
    roll: list = field(default_factory=list)
    pitch: list = field(default_factory=list)
    reached_goal: bool = False


def _monitor(sc: Scenario, conn, limit_s: float, procs: _Procs, say,
             lockstep: bool = False) -> _Flown:
    """The flown track from the vehicle's telemetry until the goal or the time limit; in
    lock-step a participant (every step's telemetry is read before the step is answered)."""
    from stealth_onboard.clock import SteppedClock
    from stealth_onboard.link.lockstep import LockstepParticipant
    from stealth_onboard.link.messages import LockstepStep

    flown = _Flown()
    goal = np.asarray(sc.goal_km)
    step = LockstepParticipant(SteppedClock(), conn.send) if lockstep else None
    last_say = MONOTONIC.now()  # wall: progress messages
    # wall: a bound on a replay that hangs (lock-step: the planning takes wall time too)
    wall_limit = MONOTONIC.now() + (4.0 if lockstep else 1.0) * limit_s + 60.0
    try:
        while MONOTONIC.now() < wall_limit:
            try:
                msg = conn.recv(0.5)
            except LinkTimeout:
                if procs.dead():
                    say(f"process ended early: {', '.join(procs.dead())}")
                    break
                continue
            if msg.src_system != 1 or msg.src_component != 1:
                continue
            if isinstance(msg, LockstepStep):
                if step is not None:
                    step.on_step(msg)
                    step.finish()  # everything sent before the step has been read
                continue
            if isinstance(msg, GlobalPositionInt):
                t = msg.time_boot_ms / 1000.0
                if flown.t_s and t <= flown.t_s[-1]:
                    continue
                p = geodetic_to_enu_km(msg.lat_deg, msg.lon_deg, msg.alt_m, sc.origin)
                flown.t_s.append(t)
                flown.xyz.append(p)
                flown.course.append(math.atan2(msg.vx_m_s, msg.vy_m_s))
                if _flight_over(flown, p, t, goal, sc.goal_radius_km, limit_s, say):
                    break
                if MONOTONIC.now() - last_say > 2.0:
                    last_say = MONOTONIC.now()
                    say(_progress(t, p, goal))
            elif isinstance(msg, Attitude):
                flown.att_t.append(msg.time_boot_ms / 1000.0)
                flown.roll.append(msg.roll_rad)
                flown.pitch.append(msg.pitch_rad)
    finally:
        conn.close()
    return flown


def _write_flown(path: Path, ev) -> None:
    """The flown track with its detection figures, for a look after the replay."""
    heading = np.mod(90.0 - np.degrees(ev.course_rad), 360.0)
    rows = np.column_stack([ev.t_s, ev.xyz_km, heading, np.degrees(ev.roll_rad),
                            ev.active.sum(axis=1), ev.p_net])
    np.savetxt(path, rows, delimiter=",", fmt="%.6f",
               header="t_s,x_km,y_km,z_km,heading_deg,roll_deg,active_radars,p_net",
               comments="")


def _report(sc: Scenario, flown: _Flown, summary: dict, code, opts: ReplayOptions,
            workdir: Path) -> ReplayReport:
    t = np.asarray(flown.t_s, dtype=float)
    xyz = np.asarray(flown.xyz, dtype=float).reshape(-1, 3)
    violations: list = []
    p_h, dist, track = 0.0, 0.0, None
    p_net = np.zeros(len(t))
    if len(t) >= 2:
        at = np.asarray(flown.att_t, dtype=float)
        roll = np.interp(t, at, flown.roll) if len(at) else np.zeros(len(t))
        course = np.unwrap(np.asarray(flown.course))
        step = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(step)])
        d = np.diff(xyz, axis=0)
        pitch = np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1]))
        pitch = np.concatenate([pitch, pitch[-1:]])
        track = Track(xyz, s, t, wrap_pi(course), pitch, roll, np.zeros(len(t), dtype=int))
        ev = evaluate_track(sc, track)
        p_h, dist, p_net = ev.p_h, ev.distance_km, np.asarray(ev.p_net, dtype=float)
        _write_flown(workdir / "flown-track.csv", ev)
        # the flown track's breaches: roll and pitch from ATTITUDE (eq. 4-5), the region;
        # heading change between fixes is a turn rate, bounded by the roll limit
        att_pitch = np.asarray(flown.pitch) if len(at) else pitch
        violations = [v.to_dict() for v in check_track(xyz, roll, sc.limits, sc.region,
                                                       tol_deg=TELEMETRY_TOL_DEG,
                                                       region_tol_km=TELEMETRY_TOL_KM)]
        worst_pitch = float(np.degrees(np.max(np.abs(att_pitch)))) if len(att_pitch) else 0.0
        if worst_pitch > sc.limits.max_pitch_deg + TELEMETRY_TOL_DEG:
            violations.append({"kind": "pitch", "value": worst_pitch,
                               "limit": sc.limits.max_pitch_deg,
                               "message": f"pitch {worst_pitch:.1f} deg from ATTITUDE"})
        over_roll = (np.degrees(np.abs(np.asarray(flown.roll)))
                     > sc.limits.max_roll_deg + TELEMETRY_TOL_DEG)
        if len(at) and over_roll.any():
            violations.append({"kind": "roll", "value": float(np.degrees(np.max(np.abs(
                flown.roll)))), "limit": sc.limits.max_roll_deg,
                "message": "roll above the limit in ATTITUDE"})
    events = summary.get("events", [])
    trig = sc.trigger_times(t, xyz) if len(t) else np.full(len(sc.threats), math.inf)
    popups = []
    pop_times = sorted(float(trig[j]) for j, th in enumerate(sc.threats)
                       if th.popup and math.isfinite(trig[j]))
    heard = [e["t_vehicle_s"] for e in events if e["event"] == "threat_added"]
    for j, th in enumerate(sc.threats):
        if not th.popup:
            continue
        # the daemon stamps its events with the vehicle time it last heard, and on ArduPlane
        # the emitter's clock follows that time, so the report that brings this pop-up can
        # be stamped a little before the track's trigger time: the pop-up's answers count
        # from whichever comes first
        start = min([trig[j], *(h for h in heard if trig[j] - HEARD_LEAD_S <= h < trig[j])])
        after = [e for e in events if e["event"] == "upload_ok" and e["t_vehicle_s"] >= start]
        replans = [e for e in events if e["event"] == "replan" and e["t_vehicle_s"] >= start]
        # until the next pop-up's trigger (or the end): this pop-up's own response
        nxt = min((u for u in pop_times if u > trig[j]), default=math.inf)
        own = [e for e in after if e["t_vehicle_s"] < nxt]
        window = (t >= trig[j]) & (t < nxt)
        first = replans[0] if replans else None
        decided = [e for e in events if e["event"] == "decision"
                   and start <= e["t_vehicle_s"] < nxt]
        last = decided[-1] if decided else first
        popups.append({
            "id": th.id, "trigger_s": None if math.isinf(trig[j]) else float(trig[j]),
            "replans_after": len(replans), "uploads_after": len(after),
            "first_upload_s": after[0]["t_vehicle_s"] if after else None,
            "uploads_before_next": len(own),
            "upload_reasons": [e.get("reason") for e in own],
            "peak_p_net_before_next": float(p_net[window].max()) if window.any() else None,
            "first_decision": _decision(first), "last_decision": _decision(last)})
    cyc = summary.get("cycle_ms", {"p50": None, "p99": None, "max": None})
    return ReplayReport(
        scenario=sc.name, reached_goal=bool(flown.reached_goal), flown_distance_km=float(dist),
        p_h=float(p_h), replans=int(summary.get("replans", 0)),
        uploads_ok=int(summary.get("uploads_ok", 0)),
        uploads_failed=int(summary.get("uploads_failed", 0)),
        cycle_ms={k: cyc.get(k) for k in ("p50", "p99", "max")},
        budget_ms=float(summary.get("budget_ms", opts.budget_ms)),
        over_budget_cycles=int(summary.get("over_budget_cycles", 0)), violations=violations,
        flight_time_s=float(t[-1]) if len(t) else 0.0, popups=popups, daemon_exit_code=code,
        speedup=opts.speedup, flavour=opts.flavour,
        tlog=str(opts.tlog) if opts.tlog else None,
        reports_rejected=int(summary.get("reports_rejected", 0)), workdir=str(workdir),
        max_roll_deg=float(np.degrees(np.max(np.abs(flown.roll)))) if flown.roll else 0.0,
        clock=opts.clock, seed=opts.seed,
        budget_work=lockstep_work(opts) if opts.clock == "lockstep" else None,
        work_units_per_ms=opts.work_units_per_ms if opts.clock == "lockstep" else None,
        lockstep_steps=summary.get("lockstep_steps"), planner=opts.planner, track=track)


# -- ArduPlane SITL in the loop ---------------------------------------------------------------

HANDOVER_LEAD_S = 8.0
"""Autopilot seconds before the start at which the SITL is slowed to real time and the emitter
and the daemon are started: the daemon comes up, hears the known radars and makes its first
upload while the plane flies the last of its approach, as the built-in replay's daemon does
before its vehicle's clock starts."""
MIN_STEP_KM = 0.001
"""ArduPlane fixes closer than this to the last one kept are not part of the flown track."""
DAEMON_READY_WALL_S = 150.0
"""Wall seconds the SITL stays at real time waiting for the daemon to take charge (its first
upload, or the operator's mission judged safe). Its first route for scenario 3 took 18 s of
wall time on a loaded machine: at x5 the jet had flown 3.6 km into the radar net by then. A
planner compiling its kernel and restarted once took 70 s; the daemon itself allows its
planner 120 s to start (``planner.start_timeout_s``)."""


HEARD_LEAD_S = 2.0
"""How much earlier than the track's trigger time the daemon may stamp hearing a pop-up
(its last vehicle time plus the emitter's lead on the vehicle's clock), s."""


def _shift_events(summary: dict, t0_s: float) -> dict:
    """The daemon's events on the scenario's clock (its ``t_vehicle_s`` is ArduPlane's
    time_boot)."""
    events = [dict(e, t_vehicle_s=e["t_vehicle_s"] - t0_s) for e in summary.get("events", [])]
    return {**summary, "events": events}


def _daemon_decided(log_path: Path, n_known: int, unsafe_p_net: float = HIGH_DETECTION
                    ) -> bool:
    """The daemon's log shows, after every known radar was heard, an accepted upload or a
    decision finding the flown mission safe: it has taken charge of the flight."""
    try:
        lines = log_path.read_text(errors="replace").splitlines()
    except OSError:
        return False
    heard = 0
    for line in lines:
        if "event=threat " in line:
            heard += 1
        elif heard >= n_known and "event=upload_ok" in line:
            return True
        elif heard >= n_known and "event=candidate " in line and " current_peak=" in line:
            peak = line.split(" current_peak=", 1)[1].split()[0]
            try:
                if float(peak) <= unsafe_p_net:
                    return True
            except ValueError:
                continue
    return False


def _autopilot_state(link) -> dict:
    """The mission on ArduPlane (downloaded) and the parameters the daemon reads or sets."""
    items = link.mission_client().download()
    return {"mission": [[int(m.seq), int(m.command), int(m.frame), m.lat_deg, m.lon_deg,
                         m.alt_m] for m in items],
            "params": {n: link.get_param(n) for n in ("ROLL_LIMIT_DEG", "AIRSPEED_CRUISE")}}


def _replay_ardupilot(scenario_path, opts: ReplayOptions, say) -> ReplayReport:
    """The replay with ArduPlane SITL as the vehicle (docs/sim.md, "ArduPlane in the loop").

    SERIAL0 is this process's monitor and ground station, SERIAL1 the daemon's companion link
    (``udpin``), SERIAL2 the emitter's view of the vehicle. t = 0 of the scenario is when the
    plane passes its start on the start course; the flown track and the daemon's events are
    reported on that clock.
    """
    from sim import ardupilot as ap
    from stealth_onboard.link.connection import Connection

    started = wall_s()
    sc0 = load_scenario(scenario_path)
    airframe = ap.choose_airframe(sc0.limits.speed_m_s, opts.airframe)
    binary = ap.check_binary(ap.resolve_binary(opts.ardupilot_bin))
    speedup = float(opts.speedup or airframe.speedup)
    workdir = Path(opts.workdir or tempfile.mkdtemp(prefix="stealth-replay-ap-"))
    workdir.mkdir(parents=True, exist_ok=True)
    margin = ap.DEFAULT_ROLL_MARGIN_DEG if opts.roll_margin_deg is None else opts.roll_margin_deg
    flown_path = workdir / "scenario-as-flown.yaml"
    sc, interp = ap.interpret(scenario_path, sc0, airframe, speedup, flown_path, margin)
    opts = replace(opts, speedup=speedup, flavour="ardupilot")
    limits = replace(sc.limits, max_roll_deg=interp.roll_limit_deg,
                     max_pitch_deg=interp.pitch_limit_deg)
    p_daemon, p_monitor, p_emit_vehicle = free_udp_port(), free_udp_port(), free_udp_port()
    # a budget of planning work, not of wall ms (docs/sim.md, "ArduPlane in the loop"): the
    # daemon's answers do not depend on the machine's load; PopupPacer times them
    cfg_path = daemon_config_for(sc, p_daemon, opts, workdir, limits=limits, lockstep=True)
    summary_path = workdir / "daemon-summary.json"
    straight_s = float(np.linalg.norm(np.subtract(sc.goal_km, sc.start_km))) * 1000.0 / \
        sc.limits.speed_m_s
    limit_s = opts.time_limit_factor * straight_s + 60.0
    sitl = ap.SitlProcess(binary, airframe, ap.home_of(sc), workdir / "ardupilot", speedup,
                          {0: f"udpclient:127.0.0.1:{p_monitor}",
                           1: f"udpclient:127.0.0.1:{p_daemon}",
                           2: f"udpclient:127.0.0.1:{p_emit_vehicle}"})
    procs = _Procs()
    py = sys.executable
    flown = _Flown()
    t0_box = [math.inf]
    pacer_windows: list = []  # the real-time stretches for the daemon's answers (the report)
    recording = [True]  # the flown track ends with the flight (not with the read-back after)

    def record(m) -> None:
        if m.src_system != 1 or m.src_component != 1 or not recording[0]:
            return
        if isinstance(m, GlobalPositionInt):
            t = m.time_boot_ms / 1000.0 - t0_box[0]
            if t < 0 or (flown.t_s and t <= flown.t_s[-1]):
                return
            p = geodetic_to_enu_km(m.lat_deg, m.lon_deg, m.alt_m, sc.origin)
            # a fix repeating the last position (the EKF's output between GPS updates): its
            # zero step has no heading, and eq. 3 between fixes read it as a 136 deg turn
            if flown.xyz and math.dist(p, flown.xyz[-1]) < MIN_STEP_KM:
                return
            flown.t_s.append(t)
            flown.xyz.append(p)
            flown.course.append(math.atan2(m.vx_m_s, m.vy_m_s))
        elif isinstance(m, Attitude):
            t = m.time_boot_ms / 1000.0 - t0_box[0]
            if t >= 0 and (not flown.att_t or t > flown.att_t[-1]):
                flown.att_t.append(t)
                flown.roll.append(m.roll_rad)
                flown.pitch.append(m.pitch_rad)

    mon = Connection(f"udpin:127.0.0.1:{p_monitor}", source_system=250, source_component=190)
    link = ap.GroundLink(mon, on_message=record)
    code = None
    previous = _sigterm_raises()
    try:
        say(f"replay {sc.name} on ArduPlane {airframe.model} ({binary}), x{speedup:g}, "
            f"logs in {workdir}")
        sitl.start()
        ap.get_airborne(link, sc, airframe, say)
        items = ap.straight_items(sc)
        client = link.mission_client()
        client.upload(items)
        client.set_current(1)
        start = np.asarray(sc.start_km, dtype=float)
        u = ap.course_unit(sc)

        def to_start_km() -> float:
            return float(np.dot(start - ap.local_km(sc, link.position), u))

        lead_km = airframe.cruise_m_s * HANDOVER_LEAD_S / 1000.0
        link.wait(lambda: to_start_km() <= lead_km, 300.0, "the approach to the start")
        link.set_param("SIM_SPEEDUP", 1.0)
        gs = max(math.hypot(link.position.vx_m_s, link.position.vy_m_s), 1.0)
        t0_box[0] = link.boot_s + max(to_start_km(), 0.0) * 1000.0 / gs
        say(f"ardupilot: operator's mission of {len(items) - 1} waypoints on board; real time "
            f"for the hand-over, t = 0 at t_boot {t0_box[0]:.1f} s")
        procs.start("threats", [py, "-m", "sim", "threats", "--scenario", str(flown_path),
                                "--speedup", "1", "--t0-boot-s", f"{t0_box[0]:.3f}",
                                "--connect", f"udpout:127.0.0.1:{p_daemon}",
                                "--vehicle", f"udpin:127.0.0.1:{p_emit_vehicle}"],
                    workdir / "threats.log")
        procs.start("daemon", [py, "-m", "stealth_onboard.cli", "-v", "run", "--config",
                               str(cfg_path), "--summary", str(summary_path)],
                    workdir / "daemon.log")
        wall_end = MONOTONIC.now() + DAEMON_READY_WALL_S
        n_known = sum(not th.popup for th in sc.threats)
        while not _daemon_decided(workdir / "daemon.log", n_known) and \
                MONOTONIC.now() < wall_end:
            if procs.dead():
                raise ap.ArduPilotError(f"process ended early: {', '.join(procs.dead())} "
                                        f"(logs in {workdir})")
            link.pump(0.2)
        link.set_param("SIM_SPEEDUP", speedup)
        state = ("in charge" if _daemon_decided(workdir / "daemon.log", n_known)
                 else "not in charge yet")
        say(f"ardupilot: daemon {state} at t = {link.boot_s - t0_box[0]:.1f} s; x{speedup:g} "
            f"from here")
        pacer = ap.PopupPacer(link, speedup, [th.trigger.at_time_s for th in sc.threats
                                              if th.popup and th.trigger.at_time_s is not None],
                              workdir / "daemon.log",
                              lambda n: _daemon_decided(workdir / "daemon.log", n), n_known,
                              say=say)
        goal = np.asarray(sc.goal_km, dtype=float)
        last_say = MONOTONIC.now()
        wall_limit = MONOTONIC.now() + 3.0 * limit_s / speedup + 120.0
        while MONOTONIC.now() < wall_limit + pacer.slow_wall_s:
            link.pump(0.2)
            if not sitl.alive() or procs.dead():
                say(f"process ended early: {', '.join(procs.dead()) or 'arduplane'}")
                break
            if not flown.t_s:
                continue
            p, t = flown.xyz[-1], flown.t_s[-1]
            pacer.update(t)
            if _flight_over(flown, p, t, goal, sc.goal_radius_km, limit_s, say):
                break
            if MONOTONIC.now() - last_say > 5.0:
                last_say = MONOTONIC.now()
                say(_progress(t, p, goal))
        recording[0] = False
        pacer_windows = [list(w) for w in pacer.windows]
        code = procs.stop("daemon", 15.0)
        if sitl.alive():  # what the daemon left on the autopilot, for the tests and a look
            on_board = _autopilot_state(link)
            (workdir / "autopilot-at-end.json").write_text(json.dumps(on_board, indent=1))
    finally:
        procs.stop_all()
        sitl.stop()
        mon.close()
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    report = _report(sc, flown, _shift_events(summary, t0_box[0]), code, opts, workdir)
    report.autopilot = "ardupilot"
    report.airframe = {**interp.describe(), "set_roll_limit_deg": summary.get("bank_limit_deg"),
                       "daemon_cruise_m_s": summary.get("cruise_speed_m_s"),
                       "t0_boot_s": t0_box[0], "realtime_windows": pacer_windows,
                       "budget_work": lockstep_work(opts),
                       "work_units_per_ms": opts.work_units_per_ms}
    report.elapsed_s = wall_s() - started
    return report
