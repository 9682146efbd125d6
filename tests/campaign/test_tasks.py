"""Campaign tasks: keys, the task list, seed variants, one task run to a row (in-process)."""

import dataclasses
import json
import math

import pytest

from stealth_onboard.campaign.store import COLUMNS
from stealth_onboard.campaign.tasks import (
    WALL_COLUMNS,
    Task,
    TaskError,
    make_tasks,
    run_task,
    vary,
)
from stealth_onboard.layouts import generate, write_layouts
from stealth_onboard.scenario import load_scenario

BUDGETS = {"improved-astar": 30, "sas": 3000}


@pytest.fixture(scope="module")
def layouts(tmp_path_factory):
    d = tmp_path_factory.mktemp("layouts")
    write_layouts(d, generate("paper", 2, seed=4))
    return d


def test_one_task_per_layout_algorithm_situation_seed(layouts):
    tasks = make_tasks([layouts], ["improved-astar", "sas"], seeds=2, budgets=BUDGETS)
    assert len(tasks) == 2 * 2 * 2 * 2
    assert len({t.key for t in tasks}) == len(tasks)
    assert {(t.algorithm, t.budget) for t in tasks} == {("improved-astar", 30), ("sas", 3000)}
    # a file named twice, or once directly and once through its folder: still one task each
    again = make_tasks([layouts, next(layouts.glob("*.yaml"))], ["sas"], budgets=BUDGETS)
    assert len(again) == 2 * 2
    ref = make_tasks([layouts], ["sas"], situations=["original"], reference=True)
    assert sorted({t.algorithm for t in ref}) == ["reference", "sas"]


def test_key_follows_what_decides_the_result(layouts, tmp_path):
    t = make_tasks([layouts], ["sas"], situations=["original"], budgets=BUDGETS)[0]
    same = dataclasses.replace(t, deadline_s=t.deadline_s + 5, layout_file="elsewhere.yaml")
    assert same.key == t.key  # the stall guard and where the file lies do not decide
    for change in (dict(algorithm="improved-astar"), dict(situation="replanning"),
                   dict(seed=1), dict(budget=3001), dict(layout_sha256="0" * 64)):
        assert dataclasses.replace(t, **change).key != t.key, change
    # an edited file is a new task
    src = layouts / f"{t.layout}.yaml"
    edited = tmp_path / src.name
    text = src.read_text()
    assert "speed_km_h: 500.0" in text
    edited.write_text(text.replace("speed_km_h: 500.0", "speed_km_h: 520.0"))
    t2 = make_tasks([edited], ["sas"], situations=["original"], budgets=BUDGETS)[0]
    assert t2.layout == t.layout and t2.key != t.key


def test_bad_requests(layouts, tmp_path):
    with pytest.raises(TaskError, match="unknown algorithm 'astar'"):
        make_tasks([layouts], ["astar"])
    with pytest.raises(TaskError, match="unknown situation"):
        make_tasks([layouts], ["sas"], situations=["static"])
    with pytest.raises(TaskError, match="no such file"):
        make_tasks([tmp_path / "missing"], ["sas"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(TaskError, match="no scenario files"):
        make_tasks([tmp_path / "empty"], ["sas"])
    with pytest.raises(TaskError, match="budget of sas"):
        make_tasks([layouts], ["sas"], budgets={"sas": 0})


def test_seed_variants_are_drawn_from_seed_and_layout_only(layouts):
    sc = load_scenario(next(layouts.glob("*.yaml")))
    assert vary(sc, 0, "ab" * 32) is sc
    a, b = vary(sc, 1, "ab" * 32), vary(sc, 1, "ab" * 32)
    assert a == b and a.start_course_rad == b.start_course_rad
    assert vary(sc, 2, "ab" * 32).start_course_rad != a.start_course_rad
    turn = math.remainder(a.start_course_rad - sc.start_course_rad, 2 * math.pi)
    assert 0 < abs(turn) <= math.radians(30)
    for t0, t1 in zip(sc.threats, a.threats, strict=True):
        assert (t0.x_km, t0.y_km) == (t1.x_km, t1.y_km)
        if t0.popup and t0.trigger.at_time_s:
            assert 0.8 <= t1.trigger.at_time_s / t0.trigger.at_time_s <= 1.2


def test_a_task_flies_to_one_full_row_the_same_every_time(layouts):
    t = make_tasks([layouts], ["improved-astar"], situations=["replanning"],
                   budgets=BUDGETS)[0]
    row = run_task(t)
    assert set(row) <= set(COLUMNS)
    assert row["status"] == "ok" and row["error"] is None
    assert row["task_key"] == t.key and row["family"] == "paper"
    assert row["n_radars"] == len(load_scenario(t.layout_file).threats)
    assert row["n_calls"] == row["n_replans"] + 1 == len(row["statuses"].split(","))
    assert row["expansions"] > 0 and row["distance_km"] > 0 and 0 <= row["p_h"] <= 1
    assert row["success"] == (row["reached_goal"] and row["n_violations"] == 0)
    assert len(json.loads(row["route"])) >= 2
    again = run_task(t)
    assert {k: v for k, v in again.items() if k not in WALL_COLUMNS} == \
        {k: v for k, v in row.items() if k not in WALL_COLUMNS}


def test_the_budget_decides(layouts):
    t = make_tasks([layouts], ["sas"], situations=["original"], budgets={"sas": 5})[0]
    row = run_task(t)
    assert row["status"] == "ok"
    assert row["expansions"] <= 5 and row["n_cut"] == 1 and not row["reached_goal"]
    assert "expansion cap of 5" in row["stopped"]


def test_the_stall_guard_marks_the_row(layouts):
    t = make_tasks([layouts], ["sas"], situations=["original"], budgets=BUDGETS,
                   deadline_s=1e-9)[0]
    row = run_task(t)
    assert row["status"] == "deadline"
    assert row["p_h"] is not None  # the flight is kept, flagged


def test_a_raising_task_is_a_row_with_its_error(layouts):
    t = make_tasks([layouts], ["sas"], situations=["original"], budgets=BUDGETS)[0]
    bad = Task(t.layout, "nowhere/x.yaml", t.layout_sha256, "name: [unclosed\n", "sas",
               "original", 0, 100, 10.0)
    row = run_task(bad)
    assert row["status"] == "error" and row["success"] is False
    assert "x.yaml" in row["error"]
    assert row["p_h"] is None if "p_h" in row else True
    unknown = dataclasses.replace(t, algorithm="no-such-planner")
    row = run_task(unknown)
    assert row["status"] == "error"
    assert row["error"].startswith("ValueError: unknown algorithm 'no-such-planner'")
    assert row["n_radars"] > 0  # the layout's features are still there
