"""A replay compiles the planners' kernels before it starts any process or clock, so no
flight (a fresh checkout's first real-time replay above all) spends its start compiling in
the daemon. No process is started here: the first start is stopped by the test."""

from __future__ import annotations

from pathlib import Path

import pytest

import sim.replay as replay_mod
from sim.replay import ReplayOptions, replay
from stealth_onboard.daemon import planner_process

MISSIONS = Path(__file__).resolve().parents[2] / "missions"


class _Stop(Exception):
    pass


@pytest.mark.parametrize("clock", ["lockstep", "realtime"])
def test_kernels_are_compiled_before_the_first_process(clock, tmp_path, monkeypatch):
    events: list[str] = []

    def warm() -> float:
        events.append("compile")
        return 42.0

    def start(self, name, argv, log_path):
        events.append(f"start {name}")
        raise _Stop

    monkeypatch.setattr(planner_process, "warm_up_kernel", warm)
    monkeypatch.setattr(replay_mod._Procs, "start", start)
    said: list[str] = []
    with pytest.raises(_Stop):
        replay(MISSIONS / "scenario1.yaml",
               ReplayOptions(clock=clock, workdir=tmp_path / "work"), progress=said.append)
    assert events[0] == "compile" and events[1].startswith("start "), events
    assert any("compiled the planning kernels in 42 s" in m for m in said), said
