"""``campaign --replay``: one lock-step SITL replay per (layout, seed) on local Ray, its row
holding the replay report's figures; a second run resumes (nothing recomputed); the
deterministic columns equal a direct ``sim.replay.replay`` of the same layout and seed."""

import pytest

from stealth_onboard.campaign.store import ResultStore
from stealth_onboard.campaign.tasks import REPLAY, WALL_COLUMNS, replay_figures
from stealth_onboard.cli import main
from stealth_onboard.layouts import generate, write_layouts

pytestmark = pytest.mark.sil


@pytest.fixture(scope="module")
def layouts(tmp_path_factory):
    d = tmp_path_factory.mktemp("replay-layouts")
    write_layouts(d, generate("paper", 2, seed=3))  # 2 small layouts: ~20 s a replay
    return d


@pytest.mark.timeout(600)
def test_replay_campaign_resumes_and_equals_a_direct_replay(layouts, tmp_path, capsys):
    from sim.replay import ReplayOptions, replay

    out = tmp_path / "r.parquet"
    argv = ["campaign", str(layouts), "--replay", "--seeds", "1", "--workers", "2",
            "--out", str(out), "--json"]
    assert main(argv) == 0
    capsys.readouterr()
    rows = ResultStore(out).read().to_pylist()
    assert sorted(r["layout"] for r in rows) == ["paper-s3-k000", "paper-s3-k001"]
    for r in rows:
        assert r["status"] == "ok", r["error"]
        assert r["situation"] == REPLAY and r["algorithm"] == "improved-astar"
        assert r["reached_goal"] is not None and 0.0 <= r["p_h"] <= 1.0
        assert r["uploads_ok"] >= 1 and r["n_radars"] >= 1 and r["cycle_p50_ms"] is not None

    assert main(argv) == 0  # resumed: nothing left, the rows untouched
    assert "nothing left to run" in capsys.readouterr().err
    assert ResultStore(out).read().to_pylist() == rows

    row = next(r for r in rows if r["layout"] == "paper-s3-k000")
    rep = replay(layouts / "paper-s3-k000.yaml", ReplayOptions(seed=0))  # replay's defaults
    direct = {k: v for k, v in replay_figures(rep).items() if k not in WALL_COLUMNS}
    assert {k: row[k] for k in direct} == direct
    assert (row["p_h"], row["reached_goal"], row["distance_km"]) == \
        (rep.p_h, rep.reached_goal, rep.flown_distance_km)
