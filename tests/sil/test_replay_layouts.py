"""Lock-step replays of random layouts (``stealth_onboard.layouts``, family paper, one fixed
seed): a success rate over many flights, as OMPL's planner tests assert, not one lucky one.

Every flight must reach the goal with no breach of the vehicle's limits or the region; at
least :data:`MIN_SAFE_SHARE` of them must keep P_h below 0.5. The layouts and the lock-step
clock make the figures the same on every machine; the share is what was measured (docs/sim.md,
"Lock-step replay") minus a margin of one flight, so a change that makes the daemon fly less
safely fails it. A smaller work budget than the daemon's default keeps the wall time down
(each replay plans a few hundred cycles), and two replays fly at once (lock-step: the same
figures at any load, as ``campaign --replay --workers 2`` runs them).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import pytest

from sim.replay import ReplayOptions, replay
from stealth_onboard.layouts import generate, scenario_yaml

pytestmark = [pytest.mark.sil, pytest.mark.slow, pytest.mark.timeout(1800)]  # 10 replays

FAMILY, COUNT, SEED = "paper", 10, 12
BUDGET_WORK = 100_000  # units per cycle: 40 ms at the stated 2500 units/ms
# measured (lock-step, this family, seed and budget): 6 of 10 below 0.5 (0.013-0.226; above:
# 0.629, 0.894, 0.974, 1.0, the nets of 5-13 radars where no detour fits); minus one flight
MIN_SAFE_SHARE = 0.5


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    paths = []
    for sc in generate(FAMILY, COUNT, SEED):
        tmp = tmp_path_factory.mktemp(sc.name)
        path = tmp / f"{sc.name}.yaml"
        path.write_text(scenario_yaml(sc))
        paths.append(path)

    def fly(path):
        return replay(path, ReplayOptions(workdir=path.parent / "work", budget_work=BUDGET_WORK,
                                          lockstep_step_s=0.2)).to_dict()

    with ThreadPoolExecutor(max_workers=2) as pool:
        return list(pool.map(fly, paths))


def test_every_layout_flight_reaches_the_goal_within_the_limits(flights):
    assert len(flights) == COUNT
    for d in flights:
        assert d["clock"] == "lockstep"
        assert d["reached_goal"] and d["daemon_exit_code"] == 0, (d["scenario"], d["p_h"])
        assert d["violations"] == [], (d["scenario"], d["violations"][:3])


def test_most_layout_flights_stay_below_half(flights):
    p_h = {d["scenario"]: round(d["p_h"], 3) for d in flights}
    safe = sum(v < 0.5 for v in p_h.values())
    assert safe >= MIN_SAFE_SHARE * COUNT, p_h
