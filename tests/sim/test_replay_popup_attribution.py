"""The replay report counts a pop-up's answers from the moment the daemon heard it, which
on ArduPlane can be stamped a little before the flown track's trigger time (the daemon
stamps events with the vehicle time it last heard; the emitter's clock follows the
vehicle's). No process is started: the report is built from a made-up track and events."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.replay import HEARD_LEAD_S, ReplayOptions, _Flown, _report
from stealth_onboard.scenario import load_scenario

MISSIONS = Path(__file__).resolve().parents[2] / "missions"


def _flight(sc):
    """A straight flight from start to goal at the scenario's speed, 1 s per fix."""
    a, b = np.asarray(sc.start_km, float), np.asarray(sc.goal_km, float)
    n = int(np.linalg.norm(b - a) * 1000.0 / sc.limits.speed_m_s) + 1
    t = np.arange(n + 1, dtype=float)
    xyz = a + (b - a) * (t / n)[:, None]
    course = float(np.arctan2(*(b - a)[:2][::-1]))
    return _Flown(t_s=list(t), xyz=[list(p) for p in xyz], course=[course] * len(t),
                  att_t=list(t), roll=[0.0] * len(t), pitch=[0.0] * len(t), reached_goal=True)


def _events(t_s: float, picture: int) -> list[dict]:
    return [{"t_vehicle_s": t_s, "event": "threat_added", "radar_id": "x", "picture_id": picture},
            {"t_vehicle_s": t_s, "event": "replan", "picture_id": picture, "decision": "d"},
            {"t_vehicle_s": t_s, "event": "decision", "picture_id": picture, "decision": "d"},
            {"t_vehicle_s": t_s, "event": "upload_ok", "reason": "r", "picture_id": picture}]


def test_an_answer_stamped_just_before_the_trigger_counts(tmp_path):
    sc = load_scenario(MISSIONS / "scenario1.yaml")
    flown = _flight(sc)
    t = np.asarray(flown.t_s)
    trig = sc.trigger_times(t, np.asarray(flown.xyz))
    j = next(i for i, th in enumerate(sc.threats) if th.popup)
    assert np.isfinite(trig[j]) and trig[j] > 5.0
    for lead, counted in ((0.14, True), (HEARD_LEAD_S + 1.0, False)):
        summary = {"events": _events(float(trig[j]) - lead, 9)}
        rep = _report(sc, flown, summary, 0, ReplayOptions(), tmp_path).to_dict()
        pop = next(p for p in rep["popups"] if p["id"] == sc.threats[j].id)
        assert (pop["replans_after"], pop["uploads_before_next"]) == \
            ((1, 1) if counted else (0, 0)), (lead, pop)
        assert (pop["first_decision"] is not None) == counted
