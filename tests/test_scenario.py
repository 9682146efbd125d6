"""Scenario files: the paper's three load; bad files are rejected naming the field."""

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from stealth_onboard.scenario import ScenarioError, load_scenario

MISSIONS = Path(__file__).resolve().parent.parent / "missions"


@pytest.mark.parametrize("n,m,popups", [(1, 4, 1), (2, 8, 2), (3, 13, 3)])
def test_paper_scenarios_load(n, m, popups):
    sc = load_scenario(MISSIONS / f"scenario{n}.yaml")
    assert len(sc.threats) == m and sum(t.popup for t in sc.threats) == popups
    assert sc.start_km == (5, 5, 2) and sc.goal_km == (25, 25, 2)
    assert sc.region.x_km == (0, 25) and sc.region.z_km == (0, 3)
    assert sc.limits.speed_m_s == pytest.approx(500 / 3.6)
    assert (sc.limits.max_heading_change_deg, sc.limits.max_pitch_deg,
            sc.limits.max_roll_deg) == (60, 60, 45)
    assert sc.scans == 3
    assert sc.start_course_rad == pytest.approx(math.pi / 4)


def test_straight_line_is_unsafe_in_scenarios_2_and_3():
    from stealth_onboard.analysis.evaluate import evaluate_route

    for n in (2, 3):
        sc = load_scenario(MISSIONS / f"scenario{n}.yaml")
        assert evaluate_route(sc, [sc.start_km, sc.goal_km]).p_h > 0.8  # "well above 0.5"


def _base():
    return yaml.safe_load((MISSIONS / "scenario1.yaml").read_text())


def _write(tmp_path, data, name="bad.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


def _mutations():
    def missing_goal(d):
        del d["goal"]

    def wrong_type(d):
        d["vehicle"]["speed_km_h"] = "fast"

    def nan(d):
        d["threats"][0]["c1"] = float("nan")

    def negative_c2(d):
        d["threats"][1]["c2"] = -1e-18

    def outside(d):
        d["threats"][2]["x_km"] = 40

    def unknown_rcs(d):
        d["rcs"] = {"model": "sphere", "radius_m": 1}

    def unknown_field(d):
        d["vehicle"]["max_rol_deg"] = 45

    def popup_without_trigger(d):
        del d["threats"][3]["trigger"]

    def start_outside(d):
        d["start"]["z_km"] = 3.5

    def duplicate_id(d):
        d["threats"][1]["id"] = d["threats"][0]["id"]

    return [
        (missing_goal, "goal"), (wrong_type, "vehicle.speed_km_h"), (nan, "threats[0].c1"),
        (negative_c2, "threats[1].c2"), (outside, "threats[2]"), (unknown_rcs, "rcs.model"),
        (unknown_field, "vehicle.max_rol_deg"), (popup_without_trigger, "threats[3].trigger"),
        (start_outside, "start"), (duplicate_id, "threats[1].id"),
    ]


@pytest.mark.parametrize("mutate,field", _mutations(), ids=lambda x: getattr(x, "__name__", x))
def test_bad_scenarios_name_the_field(tmp_path, mutate, field):
    data = _base()
    data.pop("templates", None)
    mutate(data)
    path = _write(tmp_path, data)
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: {field}"), msg
    assert "expected" in msg


def test_yaml_syntax_error_names_the_line(tmp_path):
    p = tmp_path / "broken.yaml"
    p.write_text("name: x\nregion: {x_km: [0, 25]\n")
    with pytest.raises(ScenarioError, match=r"broken.yaml: .*line \d+"):
        load_scenario(p)


def test_r50_is_an_alternative_to_c2(tmp_path):
    data = _base()
    for t in data["threats"]:
        del t["c2"]
        t["r50_km"] = 20
    sc = load_scenario(_write(tmp_path, data))
    assert sc.threats[0].c2 == pytest.approx(1.0 / 20000.0**4)


def test_trigger_times_time_or_range_whichever_first(tmp_path):
    data = yaml.safe_load((MISSIONS / "scenario1.yaml").read_text())
    pop_data = next(t for t in data["threats"] if t.get("kind") == "popup")
    pop_data["trigger"]["within_range_km"] = 5
    sc = load_scenario(_write(tmp_path, data))
    pop = next(t for t in sc.threats if t.popup)
    assert pop.trigger.within_range_km == 5
    t = np.linspace(0, 200, 201)
    far = np.tile([0.0, 25.0, 3.0], (201, 1))
    assert sc.trigger_times(t, far)[-1] == pytest.approx(pop.trigger.at_time_s)
    near = np.tile([pop.x_km, pop.y_km, 2.0], (201, 1))
    assert sc.trigger_times(t, near)[-1] == 0.0
    assert sc.active_mask(t, far)[:, -1].sum() == 201 - int(pop.trigger.at_time_s)
    assert sc.active_mask(t, far, all_threats=True).all()
