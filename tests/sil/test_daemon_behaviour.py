"""The daemon against a live SITL vehicle process on 127.0.0.1: failure behaviour, SIGTERM,
signing, and garbage at the ingest.

The vehicle is `python -m sim vehicle` (started and stopped here); the daemon runs in a thread
of the test (so its counters can be read) or as `stealth-onboard run` (for SIGTERM). Waits are
generous and poll for a condition; nothing asserts on elapsed time except generous bounds.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sim.replay import ReplayOptions, daemon_config_for
from stealth_onboard.daemon.config import load_config
from stealth_onboard.daemon.service import Daemon, DaemonOptions
from stealth_onboard.link.connection import Connection
from stealth_onboard.link.messages import Heartbeat, MavType, ThreatKind, ThreatReport
from stealth_onboard.link.signing import SigningConfig
from stealth_onboard.planning.base import make_result
from stealth_onboard.planning.result import PlannerStatus
from stealth_onboard.scenario import load_scenario
from tests.sim._sim_helpers import stop_process

REPO = Path(__file__).resolve().parents[2]
SCENARIO = REPO / "missions" / "scenario1.yaml"


def poll(cond, timeout_s: float, step_s: float = 0.02):
    """True as soon as ``cond()`` is, False after ``timeout_s``."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(step_s)
    return bool(cond())


def wait_for(cond, timeout_s: float, what: str, step_s: float = 0.05):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        value = cond()
        if value:
            return value
        time.sleep(step_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


@contextlib.contextmanager
def vehicle(port: int, tmp: Path, speedup: float = 5.0, extra=()):
    log = open(tmp / "vehicle.log", "w")  # noqa: SIM115 - closed below
    proc = subprocess.Popen([sys.executable, "-m", "sim", "vehicle", "--scenario", str(SCENARIO),
                             "--connect", f"udpout:127.0.0.1:{port}", "--speedup", str(speedup),
                             "--initial-mission", "straight", *extra], cwd=REPO, stdout=log,
                            stderr=subprocess.STDOUT)
    try:
        yield proc
    finally:
        stop_process(proc)
        log.close()


@contextlib.contextmanager
def daemon_thread(cfg, planner=None, options: DaemonOptions | None = None):
    d = Daemon(cfg, options or DaemonOptions(vehicle_timeout_s=30.0), planner=planner)
    rc: list[int] = []
    t = threading.Thread(target=lambda: rc.append(d.run()), name="daemon", daemon=True)
    t.start()
    try:
        yield d
    finally:
        d.request_stop()
        t.join(15)
        assert not t.is_alive(), "the daemon did not stop within 15 s"
        assert rc == [0]


def config(tmp: Path, port: int, **opts):
    sc = load_scenario(SCENARIO)
    return load_config(daemon_config_for(sc, port, ReplayOptions(**opts), tmp))


def known_threat_reports(sender_seq_start: int = 1):
    """The scenario's known threats as THREAT_REPORTs (the emitter's job, done by hand)."""
    from stealth_onboard.geo import enu_km_to_geodetic

    sc = load_scenario(SCENARIO)
    out = []
    for i, t in enumerate(x for x in sc.threats if not x.popup):
        lat, lon, alt = enu_km_to_geodetic(t.x_km, t.y_km, t.z_km, sc.origin)
        out.append(ThreatReport(threat_id=i + 1, seq=sender_seq_start + i,
                                time_observed_usec=int(time.time() * 1e6), lat_deg=lat,
                                lon_deg=lon, alt_m=alt, c1=t.c1, c2_per_m2=t.c2,
                                kind=ThreatKind.KNOWN, name=t.id))
    return out


class StandIn:
    """A planner that returns a fixed status (and, for APPROXIMATE, sleeps past its budget)."""

    name = "stand-in"

    def __init__(self, status: PlannerStatus, sleep_s: float = 0.0):
        self.status, self.sleep_s, self.calls = status, sleep_s, 0

    def plan(self, problem, termination):
        self.calls += 1
        time.sleep(self.sleep_s)
        wp = np.vstack([problem.start_km, (problem.start_km + problem.goal_km) / 2])
        return make_result(problem, self.name, self.status, wp)

    replan = plan

    def reset(self):
        pass


def test_no_feasible_route_keeps_the_mission(tmp_path, free_udp_port):
    port = free_udp_port()
    cfg = config(tmp_path, port)
    planner = StandIn(PlannerStatus.INFEASIBLE)
    with vehicle(port, tmp_path), daemon_thread(cfg, planner) as d:
        wait_for(lambda: d.mission is not None, 30, "the vehicle's mission")
        before = d.mission.waypoints_km.copy()
        wait_for(lambda: d.counters.plans_failed >= 3, 30, "three failed plans")
        assert d.counters.uploads_ok == 0 and d.counters.uploads_failed == 0
        np.testing.assert_allclose(d.mission.waypoints_km, before)
        wait_for(lambda: d.status.stats.sent >= 1, 10, "a STATUSTEXT")


def test_over_budget_best_so_far_is_never_uploaded(tmp_path, free_udp_port):
    port = free_udp_port()
    cfg = config(tmp_path, port, budget_ms=100.0)
    planner = StandIn(PlannerStatus.APPROXIMATE, sleep_s=0.15)  # past the 100 ms budget
    with vehicle(port, tmp_path), daemon_thread(cfg, planner) as d:
        wait_for(lambda: d.counters.plans_approximate >= 3, 30, "three best-so-far results")
        assert d.counters.uploads_ok == 0
        assert d.worker.stats.over_budget >= 3


class TwoCycles:
    """A planner that needs two budgets for every route: the first call from a start answers
    APPROXIMATE, a second call from the very same start finishes (EXACT)."""

    name = "two-cycles"
    resumes_from_start = True  # like the improved A*'s trial: it goes on only from its start

    def __init__(self):
        self.starts: list[tuple] = []

    def plan(self, problem, termination):
        key = (*np.round(problem.start_km, 9).tolist(), round(problem.start_course_rad, 9))
        done = key in self.starts
        self.starts.append(key)
        wp = np.vstack([problem.start_km, problem.goal_km])
        return make_result(problem, self.name,
                           PlannerStatus.EXACT if done else PlannerStatus.APPROXIMATE, wp)

    replan = plan

    def reset(self):
        pass


@pytest.mark.parametrize("speedup", [1.0, 5.0])
def test_unfinished_plan_resumes_from_the_same_start(tmp_path, free_udp_port, speedup):
    # in real time (x1) as on a real autopilot, and faster: the next cycle resumes from where
    # the unfinished plan started, since that point was chosen far enough ahead
    port = free_udp_port()
    cfg = config(tmp_path, port)
    planner = TwoCycles()
    with vehicle(port, tmp_path, speedup=speedup), daemon_thread(cfg, planner) as d:
        wait_for(lambda: d.counters.plans_usable >= 1, 30, "a plan finished over two cycles")
        assert d.counters.plans_approximate >= 1
        assert len(set(planner.starts)) < len(planner.starts)  # a start planned twice


def test_a_search_answered_with_a_refined_route_is_resumed_all_the_same(tmp_path, free_udp_port):
    # refinement answers an unfinished search with the offered flown mission, refined (a
    # complete route, judged at once); the daemon still resumes the search from the same
    # start, or a search needing two budgets would never finish from the moving vehicle
    from stealth_onboard.planning.refine import RefinedPlanner

    port = free_udp_port()
    cfg = config(tmp_path, port)
    inner = TwoCycles()
    planner = RefinedPlanner(inner)
    finished = []
    real = inner.plan

    def plan(problem, termination):
        r = real(problem, termination)
        finished.append(r.status is PlannerStatus.EXACT)
        return r

    inner.plan = inner.replan = plan
    with vehicle(port, tmp_path, speedup=5.0), daemon_thread(cfg, planner) as d:
        wait_for(lambda: any(finished), 30, "the search finished over two cycles")
        wait_for(lambda: d.counters.plans_usable >= 2, 30, "both answers collected")
        assert d.counters.plans_approximate == 0  # every answer was a complete route
        assert len(set(inner.starts)) < len(inner.starts)  # resumed from the same start


@pytest.mark.parametrize("answer", [True, False])
def test_a_new_radar_off_the_route_is_answered_by_an_upload(tmp_path, free_udp_port, answer):
    """Decision rule 4: a radar reported far from the (safe) flown route changes nothing worth
    a swap by rules 1-3, yet with ``decision.answer_new_threats`` the vehicle is sent the route
    chosen for it, once; switched off, the flown mission stays."""
    from stealth_onboard.geo import enu_km_to_geodetic

    port = free_udp_port()
    cfg = config(tmp_path, port)
    cfg = replace(cfg, decision=replace(cfg.decision, answer_new_threats=answer))
    lat, lon, alt = enu_km_to_geodetic(24.0, 1.0, 0.0, load_scenario(SCENARIO).origin)
    far = ThreatReport(threat_id=7, seq=1, time_observed_usec=int(time.time() * 1e6),
                       lat_deg=lat, lon_deg=lon, alt_m=alt, c1=2.0,
                       c2_per_m2=1.0 / 3000.0**4, kind=ThreatKind.POPUP, name="far")
    with vehicle(port, tmp_path, speedup=2.0), daemon_thread(cfg) as d, \
            Connection(f"udpout:127.0.0.1:{port}", source_system=201,
                       source_component=158) as emitter:
        wait_for(lambda: d.counters.plans_usable >= 2, 30, "the first plans")
        assert d.store.snapshot().ids == ()  # nothing known: the straight line is the route
        before = d.counters.uploads_ok
        emitter.send(far)
        wait_for(lambda: d.store.picture_id == 1, 20, "the report applied")

        def answers():
            return [e for e in d.events if e["event"] == "upload_ok" and e["picture_id"] == 1]

        def decided():
            return [e for e in d.events if e["event"] == "decision" and e["picture_id"] == 1]
        if answer:
            up = wait_for(answers, 30, "an upload for the new radar")
            assert up[0]["reason"] in ("new_threats", "new_threats_flown"), up
            wait_for(lambda: d.counters.plans_usable >= 3 + len(decided()) + 3, 30,
                     "more cycles")
            assert len(answers()) == 1  # once per new radar set
        else:
            wait_for(decided, 30, "a decision for the new picture")
            n = d.counters.plans_usable
            wait_for(lambda: d.counters.plans_usable >= n + 3, 30, "three more decisions")
            assert answers() == [] and d.counters.uploads_ok == before
            assert decided()[-1]["decision"] == "candidate_not_better_enough"


def test_heartbeat_lost_holds_then_resumes(tmp_path, free_udp_port):
    port = free_udp_port()
    cfg = config(tmp_path, port)
    with vehicle(port, tmp_path, speedup=2.0) as proc, daemon_thread(cfg) as d:
        wait_for(lambda: d.store is not None, 30, "the daemon to start")
        for r in known_threat_reports():
            d.conn.send(r)  # any peer may send: the daemon listens on udpin
        wait_for(lambda: d.counters.plans_submitted >= 2, 30, "planning")
        proc.send_signal(signal.SIGSTOP)  # the vehicle falls silent
        wait_for(lambda: d.counters.vehicle_lost == 1 and d.counters.holds >= 2, 20,
                 "the daemon to notice and hold")
        uploads, submitted = d.counters.uploads_ok, d.counters.plans_submitted
        holds = d.counters.holds
        wait_for(lambda: d.counters.holds >= holds + 2, 10, "more held cycles")
        assert d.counters.uploads_ok == uploads  # no uploads while the vehicle is lost
        assert d.counters.plans_submitted == submitted  # nor planning
        proc.send_signal(signal.SIGCONT)
        wait_for(lambda: d.counters.plans_submitted > submitted, 20, "planning to resume")
        assert d.counters.vehicle_lost == 1


def test_bad_threat_reports_are_rejected_and_counted(tmp_path, free_udp_port):
    port = free_udp_port()
    cfg = config(tmp_path, port)
    good = known_threat_reports()[0]
    bad = [
        replace(good, threat_id=90, seq=100, c1=math.nan),
        replace(good, threat_id=91, seq=101, lat_deg=95.0),
        replace(good, threat_id=92, seq=102, c2_per_m2=-1.0),
        replace(good, threat_id=93, seq=103, lat_deg=10.0),  # absurdly far away
    ]
    with vehicle(port, tmp_path), daemon_thread(cfg) as d, \
            Connection(f"udpout:127.0.0.1:{port}", source_system=201,
                       source_component=158) as c:
        wait_for(lambda: d.store is not None, 30, "the daemon to start")
        for m in [*bad, good]:
            c.send(m)
        wait_for(lambda: d.counters.reports_accepted >= 1, 20, "the good report")
        wait_for(lambda: d.counters.reports_rejected >= len(bad), 20, "the bad ones rejected")
        ids = d.store.snapshot().ids
        assert len(ids) == 1 and not any(str(n) in i for n in (90, 91, 92, 93) for i in ids)
        wait_for(lambda: d.status.stats.sent >= 1, 10, "a STATUSTEXT about it")


def test_sigterm_stops_run_cleanly(tmp_path, free_udp_port):
    port = free_udp_port()
    cfg_path = daemon_config_for(load_scenario(SCENARIO), port, ReplayOptions(), tmp_path)
    summary = tmp_path / "summary.json"
    log = open(tmp_path / "daemon.log", "w")  # noqa: SIM115 - closed below
    with vehicle(port, tmp_path):
        proc = subprocess.Popen([sys.executable, "-m", "stealth_onboard.cli", "-v", "run",
                                 "--config", str(cfg_path), "--summary", str(summary)],
                                cwd=REPO, stdout=log, stderr=subprocess.STDOUT)
        try:
            wait_for(lambda: "event=goal" in (tmp_path / "daemon.log").read_text(), 240,
                     "the daemon to start")
            time.sleep(1.0)
            proc.send_signal(signal.SIGTERM)
            rc = proc.wait(15)
        finally:
            if proc.poll() is None:
                proc.kill()
            log.close()
    assert rc == 0
    data = json.loads(summary.read_text())
    assert data["cycles"] >= 1


def test_signed_link_rejects_unsigned_threat_reports(tmp_path, free_udp_port):
    """Vehicle and daemon talk signed; a THREAT_REPORT without a valid signature is rejected
    (counted by the link) and never reaches the threat picture; a signed one is applied."""
    port = free_udp_port()
    key = tmp_path / "link.key"
    key.write_bytes(os.urandom(32))
    cfg = config(tmp_path, port, signing_key=key)
    good = known_threat_reports()[0]
    with vehicle(port, tmp_path, extra=("--signing-key", str(key))), \
            daemon_thread(cfg) as d:
        wait_for(lambda: d.store is not None, 30, "the daemon to start with a signed vehicle")
        with Connection(f"udpout:127.0.0.1:{port}", source_system=202,
                        source_component=158) as rogue:
            for i in range(5):
                rogue.send(replace(good, threat_id=50 + i, seq=10 + i))
        wrong = SigningConfig(key=os.urandom(32), link_id=7)
        with Connection(f"udpout:127.0.0.1:{port}", source_system=203, source_component=158,
                        signing=wrong) as forger:
            for i in range(5):
                forger.send(replace(good, threat_id=60 + i, seq=20 + i))
        signed = SigningConfig.from_key_file(key, link_id=5)
        with Connection(f"udpout:127.0.0.1:{port}", source_system=204, source_component=158,
                        signing=signed) as friend:
            friend.send(good)
            wait_for(lambda: d.counters.reports_accepted >= 1, 20, "the signed report")
        stats = d.conn.stats
        assert stats.unsigned_rejected + stats.bad_signature >= 10
        assert stats.unsigned_rejected >= 5 and stats.bad_signature >= 5
        assert d.counters.reports_accepted == 1 and d.counters.reports_rejected == 0
        assert len(d.store.snapshot().ids) == 1
        assert d.vehicle.heartbeats >= 1  # the signed vehicle is heard


_WILD_FIELDS = st.fixed_dictionaries({
    "threat_id": st.integers(0, 2**32 - 1), "seq": st.integers(0, 2**32 - 1),
    "lat_deg": st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32),
                         st.floats(-1000, 1000)),
    "lon_deg": st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32),
                         st.floats(-1000, 1000)),
    "alt_m": st.floats(allow_nan=True, allow_infinity=True, width=32),
    "c1": st.floats(allow_nan=True, allow_infinity=True, width=32),
    "c2_per_m2": st.floats(allow_nan=True, allow_infinity=True, width=32),
    "kind": st.integers(0, 255)})


def _plausible_fields(origin, c2):
    """A report the daemon must accept: a radar inside the scenario's region."""
    from stealth_onboard.geo import enu_km_to_geodetic

    @st.composite
    def draw(d):
        lat, lon, _ = enu_km_to_geodetic(d(st.floats(0, 25)), d(st.floats(0, 25)), 0.0, origin)
        return {"threat_id": d(st.integers(100, 103)), "seq": None, "lat_deg": lat,
                "lon_deg": lon, "alt_m": 0.0, "c1": d(st.floats(1.0, 2.0)), "c2_per_m2": c2,
                "kind": d(st.sampled_from([ThreatKind.KNOWN, ThreatKind.POPUP]))}

    return draw()


def test_garbage_at_the_ingest_never_crashes_nor_applies(running):
    """Raw bytes, wild reports and plausible ones at the daemon's link: every report is
    counted as accepted or rejected (polled, not slept on), a rejected one leaves the picture
    as it was, an accepted one is in it, and whatever is in the picture is a valid radar."""
    d, port, sock, _hb = running
    sc = load_scenario(SCENARIO)
    seq = iter(range(1, 10**6))
    seen = {"accepted": 0, "rejected": 0}
    # a report the store refuses (c1 <= 0) closes each example: when it is counted, every
    # datagram sent before it (same order on loopback) has been read
    closing = ThreatReport(threat_id=999, seq=0, time_observed_usec=0, lat_deg=0.0,
                           lon_deg=0.0, alt_m=0.0, c1=-1.0, c2_per_m2=1e-20)

    @settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(blobs=st.lists(st.binary(min_size=0, max_size=300), min_size=0, max_size=20),
           fields=st.one_of(_WILD_FIELDS, _plausible_fields(sc.origin, sc.threats[0].c2)))
    def run(blobs, fields):
        if fields["seq"] is None:
            fields = {**fields, "seq": next(seq)}

        def total():
            return d.counters.reports_accepted + d.counters.reports_rejected

        for b in blobs:
            sock.sendto(b, ("127.0.0.1", port))
        # a cut frame in the garbage may swallow what follows it: resend the closing report
        # until one is counted, and the link's parser is in step again
        for _ in range(20):
            n = total()
            d_conn_send(port, closing)
            if poll(lambda n=n: total() > n, 2.0):
                break
        else:
            raise AssertionError("the daemon stopped counting reports after garbage")
        before = d.store.snapshot()
        counted, accepted = total(), d.counters.reports_accepted
        sent = 0
        with contextlib.suppress(ValueError, OverflowError, TypeError):
            report = ThreatReport(time_observed_usec=0, **fields)
            d_conn_send(port, report)
            sent = 1
        d_conn_send(port, closing)
        wait_for(lambda: total() >= counted + sent + 1, 20, "the daemon to count the reports")
        assert d.thread.is_alive()
        after = d.store.snapshot()
        if d.counters.reports_accepted == accepted:
            assert after.ids == before.ids  # nothing rejected touched the picture
            seen["rejected"] += sent
        else:
            assert d.counters.reports_accepted == accepted + 1
            assert any(rid.endswith(f"/{fields['threat_id']}") for rid in after.ids)
            seen["accepted"] += 1
        for rid in after.ids:  # whatever is in the picture is a valid radar
            r = after.get(rid)
            assert all(math.isfinite(v) for v in (r.x_km, r.y_km, r.z_km, r.c1, r.c2_per_m2))
            assert r.c1 > 0 and r.c2_per_m2 > 0

    run()
    # not vacuous: plausible reports got into the picture, wild ones were refused
    assert seen["accepted"] >= 5 and seen["rejected"] >= 5, seen


_SENDERS: dict[int, Connection] = {}


def d_conn_send(port: int, msg) -> None:
    if port not in _SENDERS:
        _SENDERS[port] = Connection(f"udpout:127.0.0.1:{port}", source_system=205,
                                    source_component=158)
    _SENDERS[port].send(msg)


@pytest.fixture(scope="module")
def running(tmp_path_factory):
    """One daemon (with a vehicle) for the property test's many examples."""
    tmp = tmp_path_factory.mktemp("garbage")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    cfg = config(tmp, port)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    with vehicle(port, tmp), daemon_thread(cfg) as d:
        d.thread = next(t for t in threading.enumerate() if t.name == "daemon")
        wait_for(lambda: d.store is not None, 30, "the daemon to start")
        hb = Connection(f"udpout:127.0.0.1:{port}", source_system=206, source_component=158)
        hb.send(Heartbeat(type=MavType.GCS))  # so the daemon's udpin answers us too
        yield d, port, sock, hb
        # after every example: the daemon still heartbeats to a peer
        got = []
        end = time.monotonic() + 10
        while time.monotonic() < end and not got:
            with contextlib.suppress(Exception):
                m = hb.recv(1.0)
                if isinstance(m, Heartbeat) and m.src_component == 195:
                    got.append(m)
        hb.close()
        for c in _SENDERS.values():
            c.close()
        _SENDERS.clear()
        sock.close()
        assert got, "the daemon stopped heartbeating"
