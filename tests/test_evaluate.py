"""`stealth-onboard evaluate`: every figure follows from the echoed inputs by the equations."""

import functools
import itertools
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stealth_onboard.cli import main

MISSIONS = Path(__file__).resolve().parent.parent / "missions"


def _random_route(tmp_path, n=60, seed=7):
    rng = np.random.default_rng(seed)
    path = tmp_path / "route.csv"
    lines = ["x_km,y_km,z_km,heading_deg,roll_deg"]
    for _ in range(n):
        x, y = rng.uniform(0, 25, 2)
        lines.append(f"{x:.6f},{y:.6f},{rng.uniform(0.2, 3):.6f},{rng.uniform(0, 360):.4f},"
                     f"{rng.uniform(-45, 45):.4f}")
    path.write_text("\n".join(lines) + "\n")
    return path


@functools.cache
def _outcomes(m: int) -> np.ndarray:
    """Every detect / miss outcome of m radars, one row each (2^m, m) of 0/1."""
    return np.array(list(itertools.product((0, 1), repeat=m)), dtype=bool)


def _poisson_binomial_tail(p, k):
    """Eq. 12 by enumeration: independent of the product's recursion. The sum over every
    outcome with at least k detections of its probability (the product over the radars)."""
    bits = _outcomes(len(p))
    p = np.asarray(p, dtype=float)
    prob = np.where(bits, p, 1.0 - p).prod(axis=1)
    return float(prob[bits.sum(axis=1) >= k].sum())


def test_evaluate_json_follows_from_echoed_inputs(tmp_path, capsys):
    route = _random_route(tmp_path)
    assert main(["evaluate", str(MISSIONS / "scenario3.yaml"), str(route), "--all-threats",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    a, b, c = out["rcs"]["a"], out["rcs"]["b"], out["rcs"]["c"]
    s = out["scans"]
    radars = out["radars"]
    assert out["rcs"]["model"] == "ellipsoid" and len(radars) == 13
    rows = np.loadtxt(route, delimiter=",", skiprows=1)
    assert len(out["points"]) == len(rows) == 60
    worst = 0.0

    def rel(x, y):
        return abs(x - y) / max(abs(y), 1e-300)

    for row, pt in zip(rows, out["points"], strict=True):
        assert (pt["x_km"], pt["y_km"], pt["z_km"]) == pytest.approx(tuple(row[:3]))
        assert pt["heading_deg"] == pytest.approx(row[3] % 360, abs=1e-9)
        assert pt["roll_deg"] == pytest.approx(row[4], abs=1e-9)
        phi = math.radians(90 - pt["heading_deg"])  # the paper's course: from east, CCW
        theta = math.radians(pt["roll_deg"])
        p_d = []
        for rd, r in zip(pt["radars"], radars, strict=True):
            assert rd["active"] and rd["id"] == r["id"]
            dx, dy, dz = (pt["x_km"] - r["x_km"]) * 1e3, (pt["y_km"] - r["y_km"]) * 1e3, \
                (pt["z_km"] - r["z_km"]) * 1e3
            rng_m = math.sqrt(dx * dx + dy * dy + dz * dz)  # eq. 1
            lam = math.atan2(dy, dx) - phi + math.pi  # eq. 2
            sigma = math.pi * a**2 * b**2 * c**2 / (  # eq. 6
                a**2 * math.sin(lam) ** 2 * math.cos(theta) ** 2
                + b**2 * math.sin(lam) ** 2 * math.sin(theta) ** 2
                + c**2 * math.cos(lam) ** 2) ** 2
            p_t = 1 / (1 + (r["c2"] * rng_m**4 / sigma) ** r["c1"])  # eq. 7
            pd = 1 - (1 - p_t) ** s  # eq. 8 at the point
            worst = max(worst, rel(rd["range_km"] * 1e3, rng_m), rel(rd["rcs_m2"], sigma),
                        rel(rd["p_t"], p_t), rel(rd["p_d"], pd))
            lam_w = (lam + math.pi) % (2 * math.pi) - math.pi
            assert math.radians(rd["aspect_deg"]) == pytest.approx(lam_w, abs=1e-9)
            p_d.append(pd)
        k0 = min(max(math.ceil(1.5 * math.sqrt(len(p_d)) - 1e-12), 1), len(p_d))  # eq. 9
        assert pt["k0"] == k0
        p_net = _poisson_binomial_tail(p_d, k0)  # eq. 10-12
        worst = max(worst, abs(pt["p_net"] - p_net) / max(p_net, 1e-12)
                    if p_net > 1e-12 else abs(pt["p_net"] - p_net))
    assert worst < 1e-6
    assert out["summary"]["p_h"] == max(p["p_net"] for p in out["points"])


def test_evaluate_without_all_threats_counts_popups_from_trigger(tmp_path, capsys):
    sc = MISSIONS / "scenario1.yaml"
    path = tmp_path / "line.csv"
    pts = np.c_[np.linspace(0, 0, 30), np.linspace(24, 25, 30), np.full(30, 3.0)]
    np.savetxt(path, pts, delimiter=",", header="x_km,y_km,z_km", comments="")
    assert main(["evaluate", str(sc), str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    # 1 km at 500 km/h is 7.2 s: the pop-up (50 s, 5 km range) never triggers here
    assert all(not p["radars"][3]["active"] for p in out["points"])
    assert all(p["k0"] == 3 for p in out["points"])  # M = 3: ceil(1.5 sqrt 3) = 3
    assert out["radars"][3]["active_from_s"] == 50.0  # the time trigger, after the route ends


@pytest.mark.sil  # starts a Python process
def test_evaluate_table_and_derived_attitude(tmp_path):
    path = tmp_path / "r.csv"
    path.write_text("x_km,y_km,z_km\n5,5,2\n10,8,2.5\n15,9,3\n25,25,2\n")
    res = subprocess.run([sys.executable, "-m", "stealth_onboard.cli", "evaluate",
                          str(MISSIONS / "scenario2.yaml"), str(path)],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert "P_h" in res.stdout and "violations:" in res.stdout


def test_bad_route_csv_names_line_and_column(tmp_path, capsys):
    path = tmp_path / "r.csv"
    path.write_text("x_km,y_km,z_km\n5,5,2\n10,eight,2\n")
    assert main(["evaluate", str(MISSIONS / "scenario2.yaml"), str(path)]) == 2
    err = capsys.readouterr().err
    assert "r.csv: line 3, column y_km: expected a number, got 'eight'" in err


def test_route_csv_write_that_fails_leaves_no_file_behind(tmp_path):
    from stealth_onboard.analysis.evaluate import write_route_csv

    target = tmp_path / "route.csv"
    target.mkdir()  # a folder where the file should go: the final rename fails
    with pytest.raises(OSError):
        write_route_csv(target, [[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["route.csv"]
