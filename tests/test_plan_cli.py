"""`stealth-onboard plan`: the route, its evaluation, the track CSV and the ground-station files."""

import json
from pathlib import Path

import numpy as np
import pytest

from stealth_onboard.cli import main
from stealth_onboard.evaluate import evaluate_points, read_route_csv
from stealth_onboard.mission.qgc_plan import read_plan
from stealth_onboard.mission.qgc_wpl import read_wpl
from stealth_onboard.scenario import load_scenario
from tests.mission._mavwp_probe import mavwp_load

MISSIONS = Path(__file__).resolve().parent.parent / "missions"


@pytest.mark.parametrize("algorithm", ["improved-astar", "sas"])
def test_plan_json_out_and_export(tmp_path, capsys, algorithm):
    scen = MISSIONS / "scenario1.yaml"
    out, plan_file = tmp_path / "route.csv", tmp_path / "route.plan"
    rc = main(["plan", str(scen), "--algorithm", algorithm, "--json", "--out", str(out),
               "--export", str(plan_file)])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    assert d["plan"]["algorithm"] == algorithm and d["plan"]["status"] == "exact"
    for key in ("rcs", "scans", "radars", "points", "summary"):
        assert key in d
    pts = np.array([[p["x_km"], p["y_km"], p["z_km"]] for p in d["points"]])
    assert np.linalg.norm(np.diff(pts, axis=0), axis=1).max() <= 0.1 + 1e-6
    assert d["summary"]["p_h"] == max(p["p_net"] for p in d["points"])
    wps = d["plan"]["waypoints"]
    assert (wps[0]["x_km"], wps[0]["y_km"]) == (5, 5) and (wps[-1]["x_km"], wps[-1]["y_km"]) \
        == (25, 25)
    # the track CSV reproduces the evaluation through `evaluate`
    sc = load_scenario(scen)
    xyz, heading, roll = read_route_csv(out)
    ev = evaluate_points(sc, xyz, heading, roll)
    assert ev.p_h == pytest.approx(d["summary"]["p_h"], abs=1e-5)
    # the .plan has every planned waypoint, start included (home is separate), and a fence
    # circle per known threat
    plan = read_plan(plan_file)
    assert len(plan.mission) == len(wps)
    assert len(plan.fence) == sum(not t.popup for t in sc.threats)


def test_plan_waypoints_export_loads_in_pymavlink(tmp_path):
    path = tmp_path / "route.waypoints"
    assert main(["plan", str(MISSIONS / "scenario2.yaml"), "--export", str(path)]) == 0
    ours = read_wpl(path)
    count, loaded = mavwp_load(path)
    assert count == len(ours)
    for it, w in zip(ours, loaded, strict=True):
        assert (w["x"], w["y"]) == pytest.approx((it.lat_deg, it.lon_deg), abs=1e-7)


def test_plan_rejects_bad_export_name_before_planning(tmp_path, capsys):
    assert main(["plan", str(MISSIONS / "scenario1.yaml"), "--export",
                 str(tmp_path / "x.kml")]) == 2
    assert "unknown mission file extension" in capsys.readouterr().err
