"""`stealth-onboard plan`: the route, its evaluation, the track CSV and the ground-station files."""

import json
import re
from pathlib import Path

import numpy as np
import pytest

from stealth_onboard.analysis.evaluate import evaluate_points, read_route_csv
from stealth_onboard.cli import main
from stealth_onboard.mission.items import (
    MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    MAV_CMD_NAV_WAYPOINT,
)
from stealth_onboard.mission.qgc_plan import read_plan
from stealth_onboard.mission.qgc_wpl import read_wpl
from stealth_onboard.mission.threat_zones import worst_case_rcs_m2
from stealth_onboard.physics.radar import accumulated_detection, instantaneous_detection
from stealth_onboard.planning.weights import CostWeights
from stealth_onboard.scenario import load_scenario, problem_from_scenario
from tests.mission._mavwp_probe import mavwp_load

MISSIONS = Path(__file__).resolve().parent.parent / "missions"


def _route(d) -> np.ndarray:
    """The planned waypoints of ``plan --json``'s output, (N, 3) km."""
    return np.array([[w["x_km"], w["y_km"], w["z_km"]] for w in d["plan"]["waypoints"]])


def _enu_km(items, sc) -> np.ndarray:
    """Mission items' positions (lat, lon, altitude AMSL) in the scenario's frame, (N, 3) km."""
    from stealth_onboard.geo import geodetic_to_enu_km

    return np.column_stack(geodetic_to_enu_km(np.array([it.lat_deg for it in items]),
                                              np.array([it.lon_deg for it in items]),
                                              np.array([it.alt_m for it in items]), sc.origin))


def _lat_lon(threat, sc) -> tuple[float, float]:
    """Where a threat is (lat, lon deg): a fence circle's centre carries no altitude."""
    from stealth_onboard.geo import enu_km_to_geodetic

    lat, lon, _ = enu_km_to_geodetic(threat.x_km, threat.y_km, threat.z_km, sc.origin)
    return float(lat), float(lon)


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
    # the evaluation is of the route planned: its track from the start to the goal
    np.testing.assert_allclose(pts[0], sc.start_km, atol=1e-9)
    np.testing.assert_allclose(pts[-1], sc.goal_km, atol=1e-9)
    # the .plan: the planned waypoints, start included (home is separate), and an exclusion
    # circle per known threat (pop-ups are not known at the start), centred on it, of the
    # range at which that radar detects the vehicle's worst-case RCS with P_D = 0.5
    plan = read_plan(plan_file)
    np.testing.assert_allclose(_enu_km(plan.mission, sc), _route(d), atol=1e-3)
    assert all(it.command == MAV_CMD_NAV_WAYPOINT for it in plan.mission)
    known = [t for t in sc.threats if not t.popup]
    assert len(plan.fence) == len(known)
    sigma = worst_case_rcs_m2(sc.rcs, sc.limits.max_roll_rad)
    for circle, t in zip(plan.fence, known, strict=True):
        assert circle.command == MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
        assert (circle.lat_deg, circle.lon_deg) == pytest.approx(_lat_lon(t, sc), abs=1e-7)
        p_t = instantaneous_detection(circle.param1, sigma, t.c1, t.c2)
        assert float(accumulated_detection(p_t, sc.scans)) == pytest.approx(0.5, abs=1e-6)


def test_plan_waypoints_export_is_home_then_the_route(tmp_path, capsys):
    """The QGC WPL export: home (item 0, the scenario origin), then the planned waypoints."""
    path = tmp_path / "route.waypoints"
    assert main(["plan", str(MISSIONS / "scenario2.yaml"), "--json", "--export",
                 str(path)]) == 0
    route = _route(json.loads(capsys.readouterr().out))
    sc = load_scenario(MISSIONS / "scenario2.yaml")
    ours = read_wpl(path)
    assert len(ours) == len(route) + 1
    assert (ours[0].lat_deg, ours[0].lon_deg, ours[0].alt_m) == pytest.approx(
        (sc.origin.lat_deg, sc.origin.lon_deg, sc.origin.alt_m), abs=1e-7)
    np.testing.assert_allclose(_enu_km(ours[1:], sc), route, atol=1e-3)


@pytest.mark.sil  # starts a Python process: mavwp in a fresh MAVLink-1 interpreter
def test_plan_waypoints_export_loads_in_pymavlink(tmp_path):
    """pymavlink's mavwp loads the same items from the export as our reader."""
    path = tmp_path / "route.waypoints"
    assert main(["plan", str(MISSIONS / "scenario2.yaml"), "--no-refine", "--export",
                 str(path)]) == 0
    ours = read_wpl(path)
    count, loaded = mavwp_load(path)
    assert count == len(ours)
    for it, w in zip(ours, loaded, strict=True):
        assert (w["x"], w["y"], w["z"]) == pytest.approx((it.lat_deg, it.lon_deg, it.alt_m),
                                                         abs=1e-6)
        assert (w["seq"], w["command"], w["frame"]) == (it.seq, it.command, it.frame)


def test_plan_rejects_bad_export_name_before_planning(tmp_path, capsys):
    assert main(["plan", str(MISSIONS / "scenario1.yaml"), "--export",
                 str(tmp_path / "x.kml")]) == 2
    assert "unknown mission file extension" in capsys.readouterr().err




def test_plan_refines_by_default_as_the_daemon_does(tmp_path, capsys):
    """Default `plan` gives the route the daemon's planner gives (the search wrapped in route
    refinement exactly as config.build_planner wraps it), --no-refine the bare search's; both
    flyable, the refined one no higher in peak, and the exported mission is the refined route."""
    from stealth_onboard.daemon.config import refined_planner
    from stealth_onboard.physics.limits import check_route
    from stealth_onboard.planning.registry import make_planner

    scen = MISSIONS / "scenario2.yaml"  # every threat known: the bare search peaks at ~0.29
    plan_file = tmp_path / "refined.plan"
    assert main(["plan", str(scen), "--all-threats", "--json", "--export", str(plan_file)]) == 0
    refined = json.loads(capsys.readouterr().out)
    assert main(["plan", str(scen), "--all-threats", "--json", "--no-refine"]) == 0
    bare = json.loads(capsys.readouterr().out)

    assert refined["plan"]["refined"] is True and bare["plan"]["refined"] is False
    assert bare["plan"]["refine"] is None
    info = refined["plan"]["refine"]
    assert info["search_s"] > 0 and info["elapsed_s"] > 0
    assert refined["plan"]["algorithm"] == bare["plan"]["algorithm"] == "improved-astar"

    sc = load_scenario(scen)
    problem = problem_from_scenario(sc, all_threats=True)
    daemon_like = refined_planner(make_planner("improved-astar")).plan(problem)
    bare_search = make_planner("improved-astar").plan(problem)
    np.testing.assert_allclose(_route(refined), daemon_like.waypoints_km, atol=1e-9)
    np.testing.assert_allclose(_route(bare), bare_search.waypoints_km, atol=1e-9)
    assert not np.array_equal(_route(refined), _route(bare))
    for d in (refined, bare):
        assert check_route(_route(d), problem.limits, problem.region,
                           start_course_rad=problem.start_course_rad) == []
    assert refined["summary"]["p_h"] <= bare["summary"]["p_h"] + 1e-9

    # the exported mission carries the refined route, start included, and with --all-threats
    # a fence circle for every threat, pop-ups too
    plan = read_plan(plan_file)
    assert all(it.frame == 0 for it in plan.mission)  # MAV_FRAME_GLOBAL: altitude AMSL
    np.testing.assert_allclose(_enu_km(plan.mission, sc), _route(refined), atol=1e-3)
    np.testing.assert_allclose([(c.lat_deg, c.lon_deg) for c in plan.fence],
                               [_lat_lon(t, sc) for t in sc.threats], rtol=0, atol=1e-7)


def test_plan_text_says_whether_it_refined(capsys):
    scen = str(MISSIONS / "scenario1.yaml")
    assert main(["plan", scen]) == 0
    out = capsys.readouterr().out
    assert re.search(r"^refined: yes \(search \d+ ms, refinement \d+ ms; ", out, re.M), out
    assert main(["plan", scen, "--no-refine"]) == 0
    assert "refined: no (--no-refine" in capsys.readouterr().out


def test_plan_says_when_the_rescue_search_ran(tmp_path, capsys):
    # fast-s1-k044: the trials' route is flown above 0.5, the rescue's below (planning tests)
    from stealth_onboard.layouts import generate_one, scenario_yaml

    path = tmp_path / "k044.yaml"
    path.write_text(scenario_yaml(generate_one("fast", 1, 44)))
    assert main(["plan", str(path), "--no-refine"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"^rescue: the trials' best route is flown at 0\.[5-9]\d\d, above 0\.5; "
                     r"the rescue search ended exact after \d+ states in \d+ ms with a route "
                     r"flown at 0\.[0-4]\d\d, taken$", out, re.M), out
    assert main(["plan", str(path), "--no-refine", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["plan"]["rescue"]["taken"] is True
    assert main(["plan", str(MISSIONS / "scenario1.yaml"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["plan"]["rescue"] is None
    assert main(["plan", str(MISSIONS / "scenario1.yaml")]) == 0
    assert "rescue:" not in capsys.readouterr().out


def test_plan_within_a_budget_that_the_search_misses_says_so(capsys):
    """--budget-ms: the daemon worker's deadline rule; a search that does not finish in one
    budget is reported as not refined (the daemon would resume it next cycle)."""
    scen = str(MISSIONS / "scenario3.yaml")
    rc = main(["plan", scen, "--budget-ms", "1"])
    out = capsys.readouterr().out
    assert rc == 1 and "refined: no (the search ended best_so_far" in out, out


def test_plan_text_lists_the_route_and_the_files_written(tmp_path, capsys):
    """Without --json: a line per planned waypoint (the exported mission's points) and a line
    for each file written, the track's with its number of points."""
    scen = MISSIONS / "scenario1.yaml"
    out, plan_file = tmp_path / "route.csv", tmp_path / "route.plan"
    assert main(["plan", str(scen), "--no-refine", "--out", str(out), "--export",
                 str(plan_file)]) == 0
    text = capsys.readouterr().out
    listed = [[float(v) for v in m.groups()] for m in re.finditer(
        r"^  wp +\d+: \( *(-?[\d.]+), +(-?[\d.]+), +(-?[\d.]+)\) km$", text, re.M)]
    sc = load_scenario(scen)
    np.testing.assert_allclose(listed, _enu_km(read_plan(plan_file).mission, sc), atol=2e-3)
    xyz, _, _ = read_route_csv(out)
    assert f"track written to {out} ({len(xyz)} points every <= 0.1 km)" in text
    assert f"mission written to {plan_file}" in text


def test_plan_text_says_its_p_h_counts_the_pop_ups_it_did_not_know(capsys):
    """Scenario 1's route meets the pop-up T4: the printed P_h is the route flown on without
    replanning, so the note names T4 and gives the peak against the known threats, which is
    the refinement's own figure for the route but for the pop-up margin it prices."""
    scen = str(MISSIONS / "scenario1.yaml")
    assert main(["plan", scen]) == 0
    out = capsys.readouterr().out
    p_h = float(re.search(r"^distance [\d.]+ km, P_h ([\d.]+)", out, re.M).group(1))
    note = re.search(r"^note: P_h counts the pop-ups (\S+) from their triggers .* known threats "
                     r"only P_h is ([\d.]+)", out, re.M)
    assert note and note.group(1) == "T4", out
    known = float(note.group(2))
    priced = re.search(r"priced peak P_net [\d.]+ -> ([\d.]+) \(pop-up margin ([\d.]+)\)", out)
    peak_after, margin = float(priced.group(1)), float(priced.group(2))
    # the refinement prices eq. 12 plus the pop-up margin: at least eq. 12, at most a above it
    assert margin == CostWeights().popup_margin > 0
    assert known < p_h and known - 6e-4 <= peak_after <= known + margin, out
    assert main(["plan", scen, "--all-threats"]) == 0
    assert "note: P_h counts" not in capsys.readouterr().out
