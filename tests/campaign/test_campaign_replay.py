"""``campaign --replay``: one lock-step SITL replay per (layout, algorithm, seed) on local
Ray, its row holding the replay report's figures; a second run resumes (nothing recomputed);
the deterministic columns equal a direct ``sim.replay.replay`` of the same layout, planner
and seed. Without processes: each task hands its algorithm to the replay, whose daemon
configuration names it."""


import json

import pytest
import yaml

from stealth_onboard.campaign import tasks as tasks_mod
from stealth_onboard.campaign.store import ResultStore
from stealth_onboard.campaign.tasks import REPLAY, WALL_COLUMNS, make_replay_tasks, replay_figures
from stealth_onboard.cli import main
from stealth_onboard.daemon.config import load_config
from stealth_onboard.layouts import generate, write_layouts
from stealth_onboard.planning.registry import ALGORITHMS
from stealth_onboard.scenario import load_scenario


def test_every_planner_is_replayed_with_its_name(tmp_path, monkeypatch):
    import sim.replay as sr

    write_layouts(tmp_path, generate("paper", 1, seed=3))
    tasks = make_replay_tasks([tmp_path], ALGORITHMS)
    assert sorted(t.algorithm for t in tasks) == sorted(ALGORITHMS)
    seen = []

    def fake_replay(path, opts):
        seen.append(opts.planner)
        raise RuntimeError("no processes in this test")

    monkeypatch.setattr(sr, "replay", fake_replay)
    rows = [tasks_mod.run_task(t) for t in tasks]
    assert seen == [t.algorithm for t in tasks]
    assert all(r["status"] == "error" and "no processes" in r["error"] for r in rows)
    # the daemon configuration a replay writes plans with that planner
    sc = load_scenario(next(tmp_path.glob("*.yaml")))
    for name in ALGORITHMS:
        work = tmp_path / name
        work.mkdir()
        cfg = sr.daemon_config_for(sc, 14550, sr.ReplayOptions(planner=name), work,
                                   lockstep=True)
        assert yaml.safe_load(cfg.read_text())["planner"]["name"] == name
        assert load_config(cfg).planner.name == name


def test_the_replay_budget_is_the_tasks_and_reaches_the_replay(tmp_path, monkeypatch):
    """``--budget-work`` sets every replay task's work budget per cycle (part of its key, so
    a campaign at another budget is another campaign) and the replay runs with it; without
    it the tasks carry the replay's default; it is refused without ``--replay``."""
    import sim.replay as sr

    write_layouts(tmp_path, generate("paper", 1, seed=3))
    default = make_replay_tasks([tmp_path], ["sas"])
    big = make_replay_tasks([tmp_path], ["sas"], budget_work=2_000_000)
    assert default[0].budget == int(sr.lockstep_work(sr.ReplayOptions())) != 2_000_000
    assert big[0].budget == 2_000_000 and big[0].key != default[0].key
    seen = []

    def fake_replay(path, opts):
        seen.append(opts.budget_work)
        raise RuntimeError("no processes in this test")

    monkeypatch.setattr(sr, "replay", fake_replay)
    tasks_mod.run_task(big[0])
    assert seen == [2_000_000.0]
    with pytest.raises(tasks_mod.TaskError, match="positive"):
        make_replay_tasks([tmp_path], ["sas"], budget_work=0)
    out = tmp_path / "r.parquet"
    assert main(["campaign", str(tmp_path), "--budget-work", "5", "--out", str(out)]) == 2
    assert not out.exists()


def test_a_replay_campaign_runs_one_replay_per_two_cores_by_default(tmp_path, monkeypatch):
    """A replay is three processes itself: without --workers or --address the local run
    gets cores // 2 workers (at least 1); --workers N is kept."""
    import stealth_onboard.campaign.runner as runner

    write_layouts(tmp_path, generate("paper", 1, seed=3))
    seen = []

    def fake_run_tasks(tasks, store, workers=None, **kw):
        seen.append(workers)
        raise KeyboardInterrupt  # nothing to run here: the campaign stops as at Ctrl-C

    monkeypatch.setattr(runner, "run_tasks", fake_run_tasks)
    monkeypatch.setattr("os.cpu_count", lambda: 6)
    for extra, want in (([], 3), (["--workers", "5"], 5)):
        assert main(["campaign", str(tmp_path), "--replay", "--algorithms", "sas",
                     "--out", str(tmp_path / f"r{want}.parquet"), *extra]) != 0
    assert seen == [3, 5]


@pytest.fixture(scope="module")
def layouts(tmp_path_factory):


    d = tmp_path_factory.mktemp("replay-layouts")
    write_layouts(d, generate("paper", 2, seed=3))  # 2 small layouts: ~20 s a replay
    return d


@pytest.mark.sil
@pytest.mark.timeout(900)
def test_replay_campaign_resumes_and_equals_a_direct_replay(layouts, tmp_path, capsys):
    from sim.replay import ReplayOptions, replay

    out = tmp_path / "r.parquet"
    argv = ["campaign", str(layouts), "--replay", "--algorithms", "improved-astar,sas",
            "--seeds", "1", "--workers", "2", "--out", str(out), "--json"]
    assert main(argv) == 0
    rows = ResultStore(out).read().to_pylist()
    assert sorted((r["layout"], r["algorithm"]) for r in rows) == [
        (f"paper-s3-k00{k}", a) for k in (0, 1) for a in ("improved-astar", "sas")]
    for r in rows:
        assert r["status"] == "ok", r["error"]
        assert r["situation"] == REPLAY
        assert r["reached_goal"] is not None and 0.0 <= r["p_h"] <= 1.0
        assert r["uploads_ok"] >= 1 and r["n_radars"] >= 1 and r["cycle_p50_ms"] is not None
    assert json.loads(capsys.readouterr().out)["rows"] == 4  # the summary of this run's rows
    by = {(r["layout"], r["algorithm"]): r for r in rows}
    assert any(by[(lay, "sas")]["distance_km"] != by[(lay, "improved-astar")]["distance_km"]
               for lay in ("paper-s3-k000", "paper-s3-k001"))  # two planners flew

    # resumed: nothing left, the rows untouched (of any code version: other engineers' edits
    # of sim/, daemon/ or link/ during the replays are a new version; test_store checks that)
    assert main([*argv, "--resume-any-version"]) == 0
    assert "nothing left to run" in capsys.readouterr().err
    assert ResultStore(out).read().to_pylist() == rows

    row = by[("paper-s3-k000", "sas")]
    rep = replay(layouts / "paper-s3-k000.yaml", ReplayOptions(seed=0, planner="sas"))
    direct = {k: v for k, v in replay_figures(rep).items() if k not in WALL_COLUMNS}
    assert {k: row[k] for k in direct} == direct
    assert (row["p_h"], row["reached_goal"], row["distance_km"]) == \
        (rep.p_h, rep.reached_goal, rep.flown_distance_km)
