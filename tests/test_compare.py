"""compare(): rows, the compare subcommand (--json keys, table, --plots), with a stand-in planner
and the real planners when they exist."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stealth_onboard.analysis import compare as cmp
from stealth_onboard.analysis.evaluate import evaluate_track
from stealth_onboard.cli.compare import register_compare
from stealth_onboard.planning.base import make_result
from stealth_onboard.planning.registry import ALGORITHMS
from stealth_onboard.planning.result import PlannerStatus
from stealth_onboard.scenario import load_scenario
from stealth_onboard.validation import FieldError
from tests import _scenario1_flights as flights

MISSIONS = Path(__file__).resolve().parents[1] / "missions"
JSON_KEYS = {"scenario", "situation", "algorithm", "distance_km", "p_h", "runtime_s",
             "replan_s", "reached_goal", "violations", "route"}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


class Straight:
    """A stand-in planner: a dog-leg for the original plan, straight to the goal on replan."""

    def __init__(self, name: str):
        self.name = name

    def plan(self, problem, termination):
        mid = (problem.start_km + problem.goal_km) / 2 + np.array([1.0, -1.0, 0.0])
        return make_result(problem, self.name, PlannerStatus.EXACT,
                           [problem.start_km, mid, problem.goal_km])

    def replan(self, problem, termination):
        return make_result(problem, self.name, PlannerStatus.EXACT,
                           [problem.start_km, problem.goal_km])

    def reset(self):
        pass


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="stealth-onboard")
    sub = p.add_subparsers(dest="command", required=True)
    register_compare(sub)
    return p


def _flown_at(route, t_s):
    """Where a flight along ``route`` from scenario 1's start state is at ``t_s``."""
    from stealth_onboard.physics.trajectory import sample_route

    sc = load_scenario(MISSIONS / "scenario1.yaml")
    tr = sample_route(np.array(route), sc.limits, 0.1, start_course_rad=sc.start_course_rad)
    return [float(np.interp(t_s, tr.t_s, tr.xyz_km[:, k])) for k in range(3)]


def _run(argv, monkeypatch, capsys, stand_in=True):
    if stand_in:
        monkeypatch.setattr(cmp, "make_planner", Straight)
    args = _parser().parse_args(argv)
    rc = args.func(args)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_compare_rows_in_order_with_p_h_of_the_flown_track():
    scs = [load_scenario(MISSIONS / f"scenario{i}.yaml") for i in (1, 2)]
    seen = []
    rows = cmp.compare(scs, ["improved-astar", "sas"], make=Straight,
                       progress=lambda r, done, total: seen.append((done, total)))
    assert [(r.scenario, r.situation, r.algorithm) for r in rows] == [
        (s, sit, a) for s in ("scenario1", "scenario2") for sit in cmp.SITUATIONS
        for a in ("improved-astar", "sas")]
    assert seen == [(i + 1, 8) for i in range(8)]
    by = {(r.scenario, r.situation, r.algorithm): r for r in rows}
    for r in rows:
        sc = scs[0] if r.scenario == "scenario1" else scs[1]
        # original: the static picture it was planned for; replanning: every threat from its
        # trigger on
        picture = sc.without_popups() if r.situation == "original" else sc
        ev = evaluate_track(picture, r.outcome.track)
        assert r.p_h == pytest.approx(float(ev.p_net.max()))
        if r.situation == "original":
            assert r.p_h_unreplanned == pytest.approx(evaluate_track(sc, r.outcome.track).p_h)
        assert r.distance_km == pytest.approx(r.outcome.track.length_km)
        assert r.violations == r.outcome.violations
        if r.situation == "original":
            assert r.replan_s == 0.0 and r.n_replans == 0
        else:
            assert r.n_replans == int(sc.popup_mask.sum())
            assert r.runtime_s == pytest.approx(r.outcome.original_s + r.replan_s)
    # the original row's P_h is against the static picture it was planned for (no pop-up);
    # flown on without replanning, the same route meets the pop-up from its trigger on
    orig = by[("scenario1", "original", "sas")]
    assert orig.evaluation.active.shape[1] == int((~scs[0].popup_mask).sum())
    flown_on = evaluate_track(scs[0], orig.outcome.track)
    assert flown_on.active[:, scs[0].popup_mask].any()
    assert not flown_on.active[0, scs[0].popup_mask].any()
    assert orig.p_h_unreplanned == pytest.approx(flown_on.p_h)


def test_paper_figures():
    assert cmp.paper_figures("scenario1", "original", "improved-astar") == (32.683, 0.410, 6.13)
    assert cmp.paper_figures("scenario3", "replanning", "dstar") == (44.02, 0.671, 54.06)
    assert cmp.paper_figures("scenario2", "replanning", "improved-astar-paper") == (
        36.81, 0.436, 10.37)
    assert cmp.paper_figures("elsewhere", "original", "sas") is None
    for name, table in cmp.PAPER.items():
        assert set(table) == set(cmp.SITUATIONS), name
        for sit in table.values():
            assert set(sit) == {"improved-astar", "sas", "dstar"}


def test_cli_json_has_exactly_the_documented_keys(monkeypatch, capsys):
    rc, out, err = _run(["compare", str(MISSIONS / "scenario1.yaml"), "--json",
                         "--algorithms", "improved-astar,dstar"], monkeypatch, capsys)
    assert rc == 0
    doc = json.loads(out)
    assert set(doc) == {"rows"}
    assert len(doc["rows"]) == 4
    for row in doc["rows"]:
        assert set(row) == JSON_KEYS
        assert row["scenario"] == "scenario1"
        assert row["situation"] in cmp.SITUATIONS
        assert row["algorithm"] in ("improved-astar", "dstar")
        assert isinstance(row["reached_goal"], bool) and row["reached_goal"]
        assert isinstance(row["violations"], list)
        route = np.array(row["route"])
        assert route.ndim == 2 and route.shape[1] == 3
        np.testing.assert_allclose(route[0], [5, 5, 2])
        np.testing.assert_allclose(route[-1], [25, 25, 2])
    # the route is the waypoints given, not a sampled track: original start, dog-leg, goal;
    # replanned start, takeover (50 s at 500 km/h along the first leg: the time trigger), goal
    assert [len(r["route"]) for r in doc["rows"]] == [3, 3, 3, 3]
    takeover = _flown_at(doc["rows"][0]["route"], 50.0)  # the original flight at 50 s
    for row in doc["rows"][2:]:
        np.testing.assert_allclose(row["route"][1], takeover, atol=1e-3)
    # progress: one line per row on stderr
    lines = [ln for ln in err.splitlines() if ln.startswith("[")]
    assert len(lines) == 4 and lines[-1].startswith("[4/4] scenario1 replanning dstar")


def test_cli_reaction_time_moves_the_takeover_along_the_old_route(monkeypatch, capsys):
    rc, out, _ = _run(["compare", str(MISSIONS / "scenario1.yaml"), "--json",
                       "--algorithms", "sas", "--reaction-s", "6"], monkeypatch, capsys)
    assert rc == 0
    original, replanned = json.loads(out)["rows"]
    # the takeover: 50 s (the trigger) + 6 s along the original flight (its start turn from
    # the scenario's 45 deg, then the first leg)
    np.testing.assert_allclose(replanned["route"][1], _flown_at(original["route"], 56.0),
                               atol=1e-3)
    assert not np.allclose(replanned["route"][1], _flown_at(original["route"], 50.0), atol=0.1)
    for bad in ("-1", "nan", "soon"):
        with pytest.raises(SystemExit):
            _run(["compare", str(MISSIONS / "scenario1.yaml"), "--reaction-s", bad],
                 monkeypatch, capsys)


def test_cli_refine_wraps_every_planner_and_names_its_rows(monkeypatch, capsys):
    rc, out, _ = _run(["compare", str(MISSIONS / "scenario1.yaml"), "--json",
                       "--algorithms", "sas,dstar", "--refine"], monkeypatch, capsys)
    assert rc == 0
    rows = json.loads(out)["rows"]
    assert [r["algorithm"] for r in rows] == ["sas+refine", "dstar+refine"] * 2
    assert cmp.paper_figures("scenario1", "original", "sas+refine") \
        == cmp.paper_figures("scenario1", "original", "sas")
    # the stand-in's dog-leg original plan, refined: no worse in P_h, and a different route
    plain = json.loads(_run(["compare", str(MISSIONS / "scenario1.yaml"), "--json",
                             "--algorithms", "sas"], monkeypatch, capsys)[1])["rows"][0]
    assert rows[0]["p_h"] <= plain["p_h"] + 0.005  # the track samples arcs, not the cost model
    assert rows[0]["route"] != plain["route"]


def test_cli_table_shows_paper_figures(monkeypatch, capsys):
    rc, out, _ = _run(["compare", str(MISSIONS / "scenario2.yaml"), "--algorithms", "sas"],
                      monkeypatch, capsys)
    assert rc == 0
    assert "scenario2" in out and "Table 7" in out and "MATLAB" in out
    assert "36.68" in out and "39.35" in out and "17.61" in out  # SAS, Table 7
    assert out.count("  sas ") >= 2


def test_cli_plots_are_valid_pngs(monkeypatch, capsys, tmp_path):
    rc, _, err = _run(["compare", str(MISSIONS / "scenario1.yaml"), "--json",
                       "--plots", str(tmp_path / "figs"), "--algorithms",
                       "improved-astar,sas"], monkeypatch, capsys)
    assert rc == 0
    from stealth_onboard.analysis.plots import FIGURES

    for fig in FIGURES:
        path = tmp_path / "figs" / f"scenario1_{fig}.png"
        data = path.read_bytes()
        assert data[:8] == PNG_SIGNATURE and data[12:16] == b"IHDR", fig
        width = int.from_bytes(data[16:20], "big")
        height = int.from_bytes(data[20:24], "big")
        assert width > 300 and height > 200
        assert f"wrote {path}" in err
    import matplotlib.image

    img = matplotlib.image.imread(tmp_path / "figs" / "scenario1_routexy.png")
    assert img.std() > 0.01  # not a blank canvas


def test_bad_inputs(monkeypatch, capsys, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nregion: {x_km: [0, 25]}\n")
    with pytest.raises(FieldError):
        _run(["compare", str(bad)], monkeypatch, capsys)
    with pytest.raises(FieldError):
        cmp.compare([bad], make=Straight)
    with pytest.raises(SystemExit) as exc:
        _parser().parse_args(["compare", str(bad), "--algorithms", "astar"])
    assert exc.value.code == 2
    with pytest.raises(ValueError, match="unknown algorithm"):
        cmp.compare([MISSIONS / "scenario1.yaml"], ["astar"])


@pytest.mark.sil  # starts a Python process
def test_matplotlib_is_imported_only_for_plots():
    code = ("import sys, stealth_onboard.analysis.compare; "
            "print('matplotlib' in sys.modules, 'stealth_onboard.analysis.plots' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["False", "False"]


def test_real_planners_scenario1():
    """Every registered planner's two rows on scenario 1 (the flights shared with
    planning/test_replan.py): the JSON row, P_h that of the flown track in the row's picture,
    the goal reached, no breach but D*'s turn-limit ones, and P_h against the straight line's:
    no worse where it meets only 0.06 (original), below it where the pop-up T4 sits across it
    (replanning, for the planners whose flown track is their plan), and within P_c for the two
    that keep off it."""
    sc = flights.scenario1()
    rows = flights.scenario1_rows()
    assert sorted(rows) == sorted((s, a) for s in cmp.SITUATIONS for a in ALGORITHMS)
    for (situation, algorithm), r in rows.items():
        d = r.to_dict()
        assert set(d) == JSON_KEYS
        json.dumps(d, allow_nan=False)
        picture = sc.without_popups() if situation == "original" else sc
        ev = evaluate_track(picture, r.outcome.track)
        assert r.p_h == pytest.approx(float(ev.p_net.max()))
        np.testing.assert_allclose(r.route_km[0], sc.start_km)
        if situation == "replanning":
            assert r.n_replans == 1
            assert r.runtime_s >= r.replan_s > 0.0
        what = f"{situation} {algorithm}: P_h {r.p_h:.3f}, {len(r.violations)} breaches"
        assert r.reached_goal, what
        if algorithm in flights.FLYABLE:
            assert r.violations == [], what
        else:
            assert {v.kind for v in r.violations} <= flights.DSTAR_KINDS, what
        straight = flights.straight_line_p_h(situation)
        if situation == "original":  # the paper variant flies the line itself, cut at other
            assert r.p_h <= straight + 1e-3, what  # points: its 0.1 km samples fall elsewhere
        elif algorithm != "dstar":
            assert r.p_h < straight, what
        if algorithm in flights.BELOW_P_C:
            assert r.p_h <= flights.P_C + flights.SAMPLED_PEAK_TOL, what
