"""The layout generator (stealth_onboard/layouts.py) and `stealth-onboard layouts`."""

import dataclasses
import math

import numpy as np
import pytest

from stealth_onboard.cli import main
from stealth_onboard.layouts import FAMILIES, LayoutError, generate, write_layouts
from stealth_onboard.physics.kinematics import wrap_pi
from stealth_onboard.scenario import load_scenario

N = 12


def _bare(sc):
    return dataclasses.replace(sc, source="", _net=None)


@pytest.mark.parametrize("family", FAMILIES)
def test_round_trip_through_yaml(tmp_path, family):
    scenarios = generate(family, 6, seed=3)
    paths = write_layouts(tmp_path, scenarios)
    assert [p.name for p in paths] == [f"{family}-s3-k{k:03d}.yaml" for k in range(6)]
    for sc, p in zip(scenarios, paths, strict=True):
        back = load_scenario(p)
        assert _bare(back) == sc
        assert back.start_course_rad == sc.start_course_rad
        # the same figures: the nets price a point identically
        xyz = np.array([[10.0, 12.0, 2.0], [3.0, 4.0, 1.0]])
        assert np.array_equal(back.net.p_net(xyz, np.array([0.3, 1.0]), np.zeros(2)),
                              sc.net.p_net(xyz, np.array([0.3, 1.0]), np.zeros(2)))


@pytest.mark.parametrize("family", FAMILIES)
def test_deterministic_and_layout_k_depends_only_on_seed_and_k(family):
    a = generate(family, 5, seed=11)
    assert a == generate(family, 5, seed=11)
    assert generate(family, 8, seed=11)[:5] == a
    b = generate(family, 5, seed=12)
    assert all(x.threats != y.threats for x, y in zip(a, b, strict=True))
    assert len({sc.threats for sc in a}) == 5


@pytest.mark.parametrize("family", FAMILIES)
def test_common_rules(family):
    for sc in generate(family, N, seed=5):
        start, goal = np.array(sc.start_km[:2]), np.array(sc.goal_km[:2])
        duration_s = math.dist(start, goal) / (sc.limits.speed_m_s / 1000.0)
        assert sc.region.contains(np.array([sc.start_km, sc.goal_km])).all()
        for t in sc.threats:
            xy = np.array([t.x_km, t.y_km])
            assert min(np.hypot(*(xy - start)), np.hypot(*(xy - goal))) >= 2.0
            assert sc.region.contains(np.array([t.x_km, t.y_km, t.z_km]))[0]
            assert (t.c1, t.c2) == (2.0, 4.8225e-17)
            if t.popup:
                assert 0 < t.trigger.at_time_s < duration_s


def test_paper_family_is_scenario2_frame():
    for sc in generate("paper", N, seed=5):
        assert sc.region.x_km == (0.0, 25.0) and sc.start_km == (5.0, 5.0, 2.0)
        assert 4 <= len(sc.threats) <= 13
        assert all(3 <= t.x_km <= 23 and 3 <= t.y_km <= 23 for t in sc.threats)
        assert sc.limits.speed_m_s * 3.6 == pytest.approx(500.0)


def test_dense_family():
    sides = set()
    for sc in generate("dense", N, seed=5):
        side = sc.region.x_km[1]
        assert 30 <= side <= 40 and sc.region.y_km == (0.0, side)
        assert 39 <= side * side / len(sc.threats) <= 61  # one radar per 40-60 km^2 (rounded)
        assert 2 <= int(sc.popup_mask.sum()) <= 4
        d = np.array(sc.goal_km[:2]) - np.array(sc.start_km[:2])
        axis = int(abs(d[1]) > abs(d[0]))
        ends = sorted([sc.start_km[axis], sc.goal_km[axis]])
        assert ends == pytest.approx([2.0, side - 2.0])  # opposite sides
        sides.add((axis, sc.start_km[axis] < sc.goal_km[axis]))
    assert len(sides) >= 3  # the flight direction varies


def test_fast_family():
    r_min = []
    for sc in generate("fast", 2 * N, seed=5):
        v = sc.limits.speed_m_s * 3.6
        assert 400 <= v <= 700 and 30 <= sc.limits.max_roll_deg <= 45
        r_min.append(sc.limits.min_turn_radius_km)
    assert max(r_min) > 4.0  # turn radii far beyond the paper airframe's 2 km


def test_wide_family():
    quadrants = set()
    for sc in generate("wide", N, seed=5):
        side = sc.region.x_km[1]
        assert 40 <= side <= 60 and 20 <= len(sc.threats) <= 40
        d = np.array(sc.goal_km[:2]) - np.array(sc.start_km[:2])
        assert np.hypot(*d) >= 0.5 * side
        off = abs(float(wrap_pi(sc.start_course_rad - math.atan2(d[1], d[0]))))
        assert off <= math.radians(45.0) + 1e-9
        quadrants.add((d[0] > 0, d[1] > 0))
        s, g = np.array(sc.start_km[:2]), np.array(sc.goal_km[:2])
        for t in sc.threats:  # within 16 km of the start-goal segment
            f = np.clip(np.dot([t.x_km, t.y_km] - s, g - s) / np.dot(g - s, g - s), 0, 1)
            assert np.hypot(*([t.x_km, t.y_km] - (s + f * (g - s)))) <= 16.0
    assert len(quadrants) >= 3  # any flight direction, not only SW -> NE


def test_bad_requests():
    with pytest.raises(LayoutError, match="unknown layout family 'sparse'"):
        generate("sparse", 2, 1)
    with pytest.raises(LayoutError, match="count"):
        generate("dense", -1, 1)
    with pytest.raises(LayoutError, match="seed"):
        generate("dense", 1, -4)


def test_cli_writes_files_same_seed_same_bytes(tmp_path, capsys):
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    assert main(["layouts", "--family", "dense", "--count", "3", "--seed", "7", "--out",
                 str(a)]) == 0
    assert "3 dense layouts" in capsys.readouterr().out
    assert main(["layouts", "--family", "dense", "--count", "3", "--seed", "7", "--out",
                 str(b)]) == 0
    assert main(["layouts", "--family", "dense", "--count", "3", "--seed", "8", "--out",
                 str(c)]) == 0
    files = sorted(p.name for p in a.iterdir())
    assert files == [f"dense-s7-k{k:03d}.yaml" for k in range(3)]
    assert all((a / f).read_bytes() == (b / f).read_bytes() for f in files)
    assert (a / files[0]).read_bytes() != (c / "dense-s8-k000.yaml").read_bytes()
    assert load_scenario(a / files[0]).name == "dense-s7-k000"


def test_cli_errors(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["layouts", "--family", "sparse", "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert "invalid choice: 'sparse'" in capsys.readouterr().err
    assert main(["layouts", "--family", "wide", "--count", "-2", "--out", str(tmp_path)]) == 2
    assert "count must be a non-negative integer" in capsys.readouterr().err
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["layouts", "--family", "wide", "--count", "1", "--out", str(blocker)]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "Traceback" not in err
