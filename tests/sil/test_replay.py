"""End-to-end: `stealth-onboard replay` flies the paper scenarios in SITL with the daemon
replanning, everything on 127.0.0.1 (the replay starts and stops every process itself).

The paper-scenario and lossy-link replays run in lock-step (the default: one simulation
clock, the planner stopped by a work budget, the relay's choices seeded per datagram), so
what they fly does not depend on the machine's speed or load; the PX4 and CLI ones in real
time at x10. Nothing here depends on timing luck: the
assertions are on what was flown (the vehicle's own telemetry) and on the daemon's records.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import psutil
import pytest

from sim.replay import ReplayOptions, replay
from stealth_onboard.link.messages import MavMissionResult, MissionAck
from stealth_onboard.link.tlog import read_tlog
from stealth_onboard.mission.qgc_wpl import read_wpl

MISSIONS = Path(__file__).resolve().parents[2] / "missions"


def _replay_contract(report) -> dict:
    """What every replay must show whatever the machine's speed: the flight completes, the
    daemon stops cleanly, nothing breaks a limit, the pop-ups are replanned for."""
    d = report.to_dict()
    assert d["reached_goal"], d
    assert d["daemon_exit_code"] == 0
    assert d["violations"] == [], d["violations"][:3]
    assert d["uploads_ok"] >= 1 and d["uploads_failed"] == 0
    assert d["wall"]["cycle_ms"]["p99"] is not None  # reported; judged by bench_daemon.py
    for pop in d["popups"]:
        assert pop["trigger_s"] is not None, pop
        assert pop["replans_after"] >= 1, pop
    return d


@pytest.fixture(scope="module", params=["scenario2", "scenario3"])
def paper_replay(request, tmp_path_factory):
    tmp = tmp_path_factory.mktemp(request.param)
    tlog = tmp / "daemon.tlog"
    report = replay(MISSIONS / f"{request.param}.yaml",
                    ReplayOptions(tlog=tlog, workdir=tmp / "work"))  # the defaults
    return report, tlog


def test_replay_paper_scenario(paper_replay):
    report, tlog = paper_replay
    d = _replay_contract(report)
    json.dumps(d, allow_nan=False)
    # the tlog holds the vehicle's MISSION_ACKs with result ACCEPTED, one per upload at least
    acks = [m for _, m in read_tlog(tlog) if isinstance(m, MissionAck)
            and m.src_system == 1 and m.src_component == 1]
    accepted = [a for a in acks if a.result == MavMissionResult.ACCEPTED]
    assert len(accepted) >= d["uploads_ok"]


def test_replay_paper_scenario_is_safe(paper_replay):
    """The issue's target, on a lock-step replay (the same flight on any machine): the goal
    reached, P_h of the flown track below 0.5, no violation."""
    d = paper_replay[0].to_dict()
    assert d["clock"] == "lockstep"
    assert d["reached_goal"] and d["violations"] == [], d
    assert d["p_h"] < 0.5, d


def _spin() -> subprocess.Popen:
    """A CPU-bound process (stopped by the caller, by its PID)."""
    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


def test_lockstep_replay_is_the_same_beside_a_busy_process(paper_replay, tmp_path):
    """A second lock-step replay of scenario 2, beside a process spinning on a core and at
    another speed-up (which lock-step ignores), reports the same flight: every field but
    the wall-time ones (``"wall"``) equal."""
    first = paper_replay[0].to_dict()
    if first["scenario"] != "scenario2":
        pytest.skip("one scenario is repeated (scenario 2: its pop-up T7 is where real-time "
                    "replays differed)")
    spin = _spin()
    try:
        again = replay(MISSIONS / "scenario2.yaml",
                       ReplayOptions(speedup=20, workdir=tmp_path / "work")).to_dict()
    finally:
        spin.kill()
        spin.wait(10)
    a = {k: v for k, v in first.items() if k != "wall"}
    b = {k: v for k, v in again.items() if k != "wall"}
    assert a == b, {k: (a[k], b.get(k)) for k in a if a[k] != b.get(k)}
    assert first["wall"]["lockstep_steps"] > 1000  # it did run in steps


def test_each_popup_is_answered(paper_replay):
    """Every pop-up gets a replan and an accepted upload before the next one (the issue's
    must-show; decision rule 4 answers a pop-up that does not threaten the flown route with
    the route chosen for it), each upload with its reason recorded."""
    d = paper_replay[0].to_dict()
    for pop in d["popups"]:
        assert pop["replans_after"] >= 1, pop
        first = pop["first_decision"]
        assert first is not None and first["t_vehicle_s"] >= pop["trigger_s"], pop
        assert pop["uploads_before_next"] >= 1, pop
        assert len(pop["upload_reasons"]) == pop["uploads_before_next"], pop
        assert all(isinstance(r, str) and r for r in pop["upload_reasons"]), pop
        # the peak over a part of the track is at most the track's (P_h: the target's test)
        assert 0.0 <= pop["peak_p_net_before_next"] <= d["p_h"] + 1e-12, (pop, d["p_h"])
    assert max(p["peak_p_net_before_next"] for p in d["popups"]) > 0.0


def test_replay_px4_flavour(tmp_path):
    report = replay(MISSIONS / "scenario2.yaml",  # real time x10: the flavour, quickly
                    ReplayOptions(flavour="px4", workdir=tmp_path / "work", clock="realtime",
                                  speedup=10))
    _replay_contract(report)


def _missions_sent(workdir: Path):
    """Every mission the daemon tried to upload (whether or not it learned of the outcome),
    as (lat, lon, alt) rows, from its records."""
    out = []
    for path in sorted((workdir / "missions").glob("upload-*.waypoints")):
        items = read_wpl(path)
        out.append([(round(i.lat_deg, 7), round(i.lon_deg, 7), round(i.alt_m, 1))
                    for i in items[1:]])  # [0] is the file's home row
    return out


def test_lossy_link_never_leaves_a_mixed_mission(tmp_path):
    """20 % of the vehicle-daemon packets dropped, duplicated and reordered, in lock-step (the
    relay's choices seeded per datagram: the same flight on any machine): every mission the
    vehicle accepted is the operator's or one the daemon sent whole (an upload the daemon
    counts as failed can still have been accepted, when the final ACK was lost), never a mix;
    the flight still reaches the goal."""
    work = tmp_path / "work"
    report = replay(MISSIONS / "scenario2.yaml",
                    ReplayOptions(loss=0.2, seed=3, workdir=work))
    assert report.clock == "lockstep"
    assert report.reached_goal, report.to_dict()
    sent = _missions_sent(work)
    assert sent, "the daemon uploaded nothing"
    accepted = [json.loads(line) for line in (work / "vehicle-missions.jsonl").read_text()
                .splitlines()]
    initial, later = accepted[0], accepted[1:]
    assert later, "no mission reached the vehicle through the lossy link"
    for m in later:
        rows = [(round(r[3], 7), round(r[4], 7), round(r[5], 1)) for r in m["items"][1:]]
        # ArduPilot flavour: item 0 is home; the rest must equal one whole uploaded mission
        assert any(_same_rows(rows, s) for s in sent), rows
    assert len(initial["items"]) >= 2
    relay_log = (work / "relay.log").read_text()
    assert "dropped=" in relay_log and "dropped=0 " not in relay_log


def _same_rows(a, b) -> bool:
    return len(a) == len(b) and all(
        abs(x[0] - y[0]) < 2e-7 and abs(x[1] - y[1]) < 2e-7 and abs(x[2] - y[2]) < 0.2
        for x, y in zip(a, b, strict=True))


def test_replay_plots_and_cli_json(tmp_path):
    """The README's main command, through the CLI, with plots."""
    import subprocess
    import sys

    plots = tmp_path / "plots"
    res = subprocess.run([sys.executable, "-m", "stealth_onboard.cli", "replay",
                          str(MISSIONS / "scenario1.yaml"), "--json", "--plots", str(plots),
                          "--speedup", "10", "--realtime",
                          "--workdir", str(tmp_path / "work")],
                         capture_output=True, text=True, timeout=240)
    assert res.returncode == 0, res.stderr[-2000:]
    d = json.loads(res.stdout)
    for key in ("reached_goal", "flown_distance_km", "p_h", "replans", "uploads_ok",
                "uploads_failed", "budget_ms", "violations", "clock", "seed"):
        assert key in d
    assert d["clock"] == "realtime"
    assert set(d["wall"]) == {"cycle_ms", "over_budget_cycles", "speedup", "tlog", "workdir",
                              "elapsed_s", "lockstep_steps"}
    assert set(d["wall"]["cycle_ms"]) == {"p50", "p99", "max"}
    assert d["reached_goal"] and np.isfinite(d["flown_distance_km"])
    assert "t = " in res.stderr  # progress while it runs
    pngs = sorted(plots.glob("*.png"))
    assert pngs and all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)


def test_terminated_replay_stops_its_processes(tmp_path):
    """The vehicle, emitter and daemon run in their own sessions, so a SIGTERM to the replay
    does not reach them: the replay must stop them itself."""
    proc = subprocess.Popen([sys.executable, "-m", "stealth_onboard.cli", "replay",
                             str(MISSIONS / "scenario1.yaml"), "--speedup", "10",
                             "--workdir", str(tmp_path / "work")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        parent = psutil.Process(proc.pid)
        deadline = time.monotonic() + 60
        children: list = []
        while time.monotonic() < deadline and len(children) < 3:
            children = parent.children(recursive=True)
            time.sleep(0.2)
        assert len(children) >= 3, children  # vehicle, threat emitter, daemon
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(60) != 0
        _, alive = psutil.wait_procs(children, timeout=30)
        assert alive == [], alive
    finally:
        if proc.poll() is None:
            proc.kill()
