"""The summary's figures on a hand-made table, the reference comparison and the report."""

import pytest

from stealth_onboard.campaign.report import write_report
from stealth_onboard.campaign.summary import format_summary, summarize


def _r(layout, alg, p_h, t, *, sit="original", fam="dense", ok=True, status="ok", dist=30.0,
       m=20, seed=0):
    return {"task_key": f"{layout}|{alg}|{sit}|{seed}", "layout": layout,
            "layout_sha256": layout * 4, "algorithm": alg, "situation": sit, "family": fam,
            "seed": seed, "status": status, "p_h": None if status == "error" else p_h,
            "runtime_s": None if status == "error" else t, "success": ok and status != "error",
            "distance_km": dist, "n_radars": m, "speed_km_h": 500.0, "bank_deg": 45.0,
            "reached_goal": ok}


ROWS = [
    _r("L1", "sas", 0.1, 1.0), _r("L2", "sas", 0.2, 2.0), _r("L3", "sas", 0.6, 3.0, ok=False),
    _r("L4", "sas", 0.9, 10.0, status="deadline"), _r("L5", "sas", 0, 0, status="error"),
    _r("L1", "sas", 0.3, 4.0, fam="wide"),
]


def test_group_figures():
    s = summarize(ROWS)
    g = {(x["algorithm"], x["situation"], x["family"]): x for x in s["groups"]}
    d = g[("sas", "original", "dense")]
    assert d["n"] == 5
    assert d["success"] == pytest.approx(3 / 5)  # L1, L2, L4 (a deadline row that got there)
    # P_h over the rows that flew (L1-L4): 0.1 0.2 0.6 0.9
    assert d["p_h_median"] == pytest.approx(0.4)
    assert d["p_h_p90"] == pytest.approx(0.6 + 0.7 * 0.3)  # linear: rank 2.7
    assert d["p_h_below_0_5"] == pytest.approx(0.5)
    assert d["plan_s_median"] == pytest.approx(2.5)
    assert d["plan_s_p99"] == pytest.approx(3.0 + 0.97 * 7.0)
    assert (d["n_deadline"], d["n_error"]) == (1, 1)
    w = g[("sas", "original", "wide")]
    assert (w["n"], w["success"], w["p_h_median"]) == (1, 1.0, 0.3)
    assert "reference" not in s
    text = format_summary(s)
    assert "sas" in text and "dense" in text and "wide" in text


def test_gap_to_the_reference_and_fly_through():
    rows = [
        _r("A", "reference", 0.20, 60, dist=30.0),
        _r("A", "sas", 0.205, 1, dist=31.0),  # within the tolerance, 3 % longer: matched
        _r("B", "reference", 0.10, 60, dist=30.0),
        _r("B", "sas", 0.05, 1, dist=33.0),  # lower P_h at 10 % more length: longer
        _r("C", "reference", 0.30, 60),
        _r("C", "sas", 0.95, 1),  # behind, and through the net where the reference is not
        _r("D", "reference", 0.40, 60),
        _r("D", "sas", 0.7, 1, ok=False),  # failed, and through the net
        _r("E", "reference", 0.60, 60),
        _r("E", "sas", 0.8, 1),  # behind; the reference is above 0.5 too: not fly-through
        _r("F", "reference", 0.1, 60, ok=False),
        _r("F", "sas", 0.9, 1),  # the reference did not succeed: not a pair
        _r("G", "sas", 0.9, 1),  # no reference row
    ]
    s = summarize(rows)
    (g,) = s["reference"]["gaps"]
    assert (g["algorithm"], g["situation"]) == ("sas", "original")
    assert (g["pairs"], g["matched"], g["longer"], g["behind"], g["failed"]) == (5, 1, 1, 2, 1)
    dp = sorted([0.005, -0.05, 0.65, 0.2])
    assert g["gap_median"] == pytest.approx((dp[1] + dp[2]) / 2)
    assert g["gap_max"] == pytest.approx(0.65)
    assert g["fly_through"] == 2
    through = s["reference"]["fly_through"]
    assert [(f["layout"], f["p_h"], f["p_h_reference"]) for f in through] == [
        ("C", 0.95, 0.30), ("D", 0.7, 0.40)]
    text = format_summary(s)
    assert "sas original: C P_h 0.950, reference 0.300" in text


def test_a_partial_campaign_says_so():
    s = summarize(ROWS[:2], total=10)
    assert "8 of 10 tasks have no result yet" in format_summary(s)


def test_report_writes_the_three_figures(tmp_path):
    rows = [*ROWS, *(_r(f"R{k}", "improved-astar", 0.1 * k, 0.5 * k, m=15 + k, sit=sit)
                     for k in range(6) for sit in ("original", "replanning"))]
    paths = write_report(rows, tmp_path / "rep")
    assert sorted(p.name for p in paths) == ["p_h_ecdf.png", "plan_time_vs_radars.png",
                                             "success_vs_radars.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000
