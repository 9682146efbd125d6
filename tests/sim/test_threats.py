"""The threat emitter: known threats at start and restated, pop-ups when their trigger fires,
seq semantics; and the ``python -m sim threats`` process on a real link."""

from __future__ import annotations

import time
from dataclasses import replace

import pytest

from sim.threats import ThreatEmitter
from stealth_onboard.geo import geodetic_to_enu_km
from stealth_onboard.link.messages import GlobalPositionInt, ThreatKind, ThreatReport
from stealth_onboard.scenario import Trigger, load_scenario
from tests.sim._sim_helpers import SIM_SCENARIO, sim_process, track_km, watcher, write_scenario


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(SIM_SCENARIO)


def test_known_at_start_popup_at_its_time(scenario):
    em = ThreatEmitter(scenario, known_period_s=10.0)
    first = em.due(0.0)
    assert [r.name for r in first] == ["T1", "T2", "T3"]
    assert all(r.kind == ThreatKind.KNOWN for r in first)
    assert [r.threat_id for r in first] == [1, 2, 3]
    assert em.due(5.0) == []
    again = em.due(10.0)
    assert [r.name for r in again] == ["T1", "T2", "T3"]
    seqs = [r.seq for r in first + again]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)  # +1 for every report
    assert not [r for r in em.due(49.9) if r.name == "T4"]
    pop = [r for r in em.due(50.0) if r.name == "T4"]
    assert len(pop) == 1 and pop[0].kind == ThreatKind.POPUP
    # the position is the scenario's, through the origin
    x, y, z = geodetic_to_enu_km(pop[0].lat_deg, pop[0].lon_deg, pop[0].alt_m, scenario.origin)
    assert (x, y, z) == pytest.approx((15.0, 10.0, 0.0), abs=1e-6)
    assert pop[0].c1 == 1.5 and pop[0].c2_per_m2 == pytest.approx(6.25e-18)
    assert pop[0].radius_m == pytest.approx(20000.0)


def test_range_trigger_needs_the_vehicle_position(scenario):
    threats = tuple(replace(t, trigger=Trigger(None, 5.0)) if t.popup else t
                    for t in scenario.threats)
    sc = replace(scenario, threats=threats, _net=None)
    em = ThreatEmitter(sc)
    em.due(0.0)
    assert "T4" not in em.fired()
    em.observe_vehicle_km((5.0, 5.0, 2.0))
    assert not [r for r in em.due(30.0) if r.name == "T4"]
    em.observe_vehicle_km((12.0, 10.0, 2.0))  # 3.6 km slant range
    pop = [r for r in em.due(31.0) if r.name == "T4"]
    assert pop and em.fired()["T4"] == 31.0


def test_limited_repeats(scenario):
    em = ThreatEmitter(scenario, known_period_s=1.0, known_repeats=2)
    n = sum(len(em.due(float(t))) for t in range(10))
    assert n == 3 * 3  # three known threats, first report + 2 restatements


@pytest.mark.sil
def test_emitter_process_time_trigger(free_udp_port, tmp_path):
    port = free_udp_port()
    t0 = time.time() + 4.0  # room for the process to start (imports, dialect)
    with watcher(f"udpin:127.0.0.1:{port}") as w, sim_process(
            ["threats", "--scenario", str(SIM_SCENARIO), "--connect", f"udpout:127.0.0.1:{port}",
             "--speedup", "25", "--t0-unix", repr(t0), "-v"], tmp_path / "threats.log"):
        w.wait_for(lambda w: {r.name for r in w.of(ThreatReport)} >= {"T1", "T2", "T3"}, 20,
                   "the known threats")
        assert not [r for r in w.of(ThreatReport) if r.name == "T4"]
        # pop-up at 50 s sim = t0 + 2 s wall at x25
        w.wait_for(lambda w: any(r.name == "T4" for r in w.of(ThreatReport)), 20, "the pop-up")
        # not before its sim time (50 s = t0 + 2 s of wall at x25); the wait's 20 s bound only
        # means "did not hang" (the process's clock cannot be injected; its sim-time stamp
        # below is the exact check)
        assert time.time() >= t0 + 50 / 25 - 0.1
        pop = next(r for r in w.of(ThreatReport) if r.name == "T4")
        assert pop.kind == ThreatKind.POPUP
        assert pop.time_observed_usec == pytest.approx((t0 + 50.0) * 1e6, abs=1e3)
        reports = w.of(ThreatReport)
        assert [r.seq for r in reports] == sorted(r.seq for r in reports)


@pytest.mark.sil
def test_range_trigger_from_the_vehicle_position(free_udp_port, tmp_path):
    """A pop-up with only a range trigger fires when the vehicle process (flying the straight
    initial mission) comes within range; the emitter follows the vehicle's clock."""
    scen = write_scenario(tmp_path / "range_trigger.yaml", popup_trigger="{within_range_km: 5}")
    scenario = load_scenario(scen)
    tele, to_emitter, companion = free_udp_port(), free_udp_port(), free_udp_port()
    with watcher(f"udpin:127.0.0.1:{tele}") as vw, \
            watcher(f"udpin:127.0.0.1:{companion}", sysid=251) as cw, \
            sim_process(["threats", "--scenario", str(scen),
                         "--connect", f"udpout:127.0.0.1:{companion}",
                         "--vehicle", f"udpin:127.0.0.1:{to_emitter}", "--speedup", "25",
                         "-v"], tmp_path / "threats.log"), \
            sim_process(["vehicle", "--scenario", str(scen), "--initial-mission", "straight",
                         "--connect", f"udpout:127.0.0.1:{tele}",
                         "--connect", f"udpout:127.0.0.1:{to_emitter}", "--speedup", "25"],
                        tmp_path / "vehicle.log"):
        cw.wait_for(lambda w: {r.name for r in w.of(ThreatReport)} >= {"T1", "T2", "T3"}, 30,
                    "the known threats")
        cw.wait_for(lambda w: any(r.name == "T4" for r in w.of(ThreatReport)), 30, "T4")
        fired_wall = next(t for t, m in cw.messages
                          if isinstance(m, ThreatReport) and m.name == "T4")
    # where was the vehicle when T4 was reported? It started out of range, had come within
    # 5 km before the report, and the report followed that (generously: within 10 s of wall
    # time, whatever the machine's load)
    with vw._lock:
        seen = [(t, m) for t, m in vw.messages if isinstance(m, GlobalPositionInt)]
    t4 = next(t for t in scenario.threats if t.id == "T4")

    def dist(m):
        p = track_km([m], scenario)[0]
        return ((p[0] - t4.x_km) ** 2 + (p[1] - t4.y_km) ** 2 + (p[2] - t4.z_km) ** 2) ** 0.5

    assert dist(seen[0][1]) > 5.0  # the vehicle started out of range
    inside = [t for t, m in seen if dist(m) <= 5.0]
    assert inside and inside[0] <= fired_wall  # it had come within range before the report
    assert fired_wall - inside[0] < 10.0  # and the report followed
