"""`stealth-onboard replay --planner`: the daemon's planner.name, named in the report.

No processes: ``sim.replay.replay`` is replaced by one that builds the report of an empty
flight with the options it was given (sim.replay._report, as a real replay does)."""

import json
from pathlib import Path

import pytest

import sim.replay
from stealth_onboard.cli import main
from stealth_onboard.planning.registry import ALGORITHMS
from stealth_onboard.scenario import load_scenario

SCEN1 = str(Path(__file__).resolve().parent.parent / "missions" / "scenario1.yaml")


@pytest.fixture
def given(monkeypatch, tmp_path):
    seen = []

    def fake_replay(scenario, opts, progress=None):
        seen.append(opts)
        cfg = sim.replay.daemon_config_for(load_scenario(scenario), 1, opts, tmp_path)
        seen.append(cfg.read_text())
        return sim.replay._report(load_scenario(scenario), sim.replay._Flown(), {}, 0, opts,
                                  tmp_path)

    monkeypatch.setattr(sim.replay, "replay", fake_replay)
    return seen


@pytest.mark.parametrize("name", ALGORITHMS)
def test_planner_reaches_the_daemon_config_and_the_report(name, given, capsys):
    main(["replay", SCEN1, "--planner", name, "--json"])
    opts, cfg = given
    assert opts.planner == name
    assert f"name: {name}" in cfg
    assert json.loads(capsys.readouterr().out)["planner"] == name


def test_default_planner_is_the_registry_default(given, capsys):
    main(["replay", SCEN1])
    assert given[0].planner == "improved-astar"
    assert "(improved-astar, " in capsys.readouterr().out


def test_an_unknown_planner_is_refused_naming_the_option(given, capsys):
    with pytest.raises(SystemExit) as done:
        main(["replay", SCEN1, "--planner", "bfs"])
    assert done.value.code == 2
    assert "--planner" in capsys.readouterr().err
    assert given == []
