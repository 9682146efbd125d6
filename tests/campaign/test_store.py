"""The Parquet results folder: round trip (pyarrow, pandas, polars if installed), resume by
code version, compaction, the lock."""

import os
import subprocess
import sys

import pandas as pd
import pyarrow.parquet as pq
import pytest

from stealth_onboard.campaign import runner, version
from stealth_onboard.campaign.store import (
    COLUMNS,
    ResultStore,
    StoreError,
    pick_rows,
    rows_to_table,
)
from stealth_onboard.campaign.tasks import make_tasks, run_task
from stealth_onboard.layouts import generate, write_layouts

OLD = "0.0.1+000000000000"  # a code version that is not this checkout's


def _row(key, **kw):
    r = {"task_key": key, "code_version": version.code_version(),
         "layout": key.split("|")[0], "algorithm": "sas",
         "situation": "original", "seed": 0, "status": "ok", "p_h": 0.25, "success": True,
         "n_radars": 12, "route": "[[0, 0, 2]]"}
    r.update(kw)
    return r


def test_round_trip_with_pyarrow_and_pandas(tmp_path):
    out = tmp_path / "r.parquet"
    st = ResultStore(out)
    st.append([_row("a|x"), _row("b|x", p_h=None, status="error", error="ValueError: no")])
    st.append([_row("c|x", n_radars=30)])
    assert len(st.parts()) == 2
    t = pq.read_table(out)
    assert t.num_rows == 3 and tuple(t.schema.names) == COLUMNS
    df = pd.read_parquet(out)
    assert sorted(df["task_key"]) == ["a|x", "b|x", "c|x"]
    assert df.set_index("task_key").loc["c|x", "n_radars"] == 30
    assert pd.isna(df.set_index("task_key").loc["b|x", "p_h"])
    assert st.keys() == {"a|x", "b|x", "c|x"}
    st.compact()
    assert len(st.parts()) == 1
    assert sorted(pq.read_table(out).column("task_key").to_pylist()) == ["a|x", "b|x", "c|x"]


def test_round_trip_with_polars(tmp_path):
    pl = pytest.importorskip("polars")  # not a dependency: checked where it is installed
    st = ResultStore(tmp_path / "r.parquet")
    st.append([_row("a|x")])
    st.append([_row("b|x", n_radars=30)])
    df = pl.read_parquet(str(st.path / "*.parquet"))
    assert sorted(df["task_key"].to_list()) == ["a|x", "b|x"]
    assert tuple(df.columns) == COLUMNS


def test_a_real_row_round_trips_exactly(tmp_path):
    d = tmp_path / "layouts"
    write_layouts(d, generate("paper", 1, seed=4))
    row = run_task(make_tasks([d], ["sas"], situations=["replanning"],
                              budgets={"sas": 3000})[0])
    st = ResultStore(tmp_path / "r.parquet")
    st.append([row])
    back = st.read().to_pylist()[0]
    assert back == {c: row.get(c) for c in COLUMNS}


def test_duplicates_are_read_once_and_unknown_columns_refused(tmp_path):
    st = ResultStore(tmp_path / "r.parquet")
    st.append([_row("a|x", p_h=0.1)])
    st.append([_row("a|x", p_h=0.9), _row("b|x")])  # as after a crash inside compact()
    rows = st.read().to_pylist()
    assert [(r["task_key"], r["p_h"]) for r in rows] == [("a|x", 0.1), ("b|x", 0.25)]
    with pytest.raises(StoreError, match="unknown columns"):
        rows_to_table([_row("c|x", colour="red")])


def test_no_half_written_part_is_visible(tmp_path):
    st = ResultStore(tmp_path / "r.parquet")
    st.append([_row("a|x")])
    (st.path / ".part-x.parquet.tmp").write_bytes(b"PAR1 half a file")
    assert pq.read_table(st.path).num_rows == 1
    assert st.keys() == {"a|x"}


def test_out_must_be_a_results_folder_and_one_writer(tmp_path):
    f = tmp_path / "file.parquet"
    f.write_bytes(b"x")
    with pytest.raises(StoreError, match="not a campaign results folder"):
        ResultStore(f)
    a = ResultStore(tmp_path / "r.parquet")
    a.lock()
    with pytest.raises(StoreError, match="in use by another campaign"):
        ResultStore(tmp_path / "r.parquet").lock()
    a.unlock()
    # a lock left by a process that is gone is taken over
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    (tmp_path / "r.parquet" / ".lock").write_text(dead)
    b = ResultStore(tmp_path / "r.parquet")
    b.lock()
    assert (tmp_path / "r.parquet" / ".lock").read_text() == str(os.getpid())
    b.unlock()


def test_resume_runs_nothing_when_every_task_is_stored(tmp_path, monkeypatch):
    d = tmp_path / "layouts"
    write_layouts(d, generate("paper", 2, seed=4))
    tasks = make_tasks([d], ["sas"], budgets={"sas": 3000})
    st = ResultStore(tmp_path / "r.parquet")
    st.append([_row(t.key) for t in tasks])

    def no_ray(*a, **k):
        raise AssertionError("Ray was started although every task was stored")

    monkeypatch.setattr(runner, "start_ray", no_ray)
    with open(os.devnull, "w") as devnull:
        prog = runner.run_tasks(tasks, st, out=devnull)
    assert (prog.total, prog.skipped, prog.done) == (4, 4, 0)


def test_resume_runs_only_the_missing_tasks(tmp_path, monkeypatch):
    """The runner's loop with Ray replaced by an in-process stand-in: what it is asked to
    run is exactly the tasks not in the store, and each row lands once."""
    d = tmp_path / "layouts"
    write_layouts(d, generate("paper", 2, seed=4))
    tasks = make_tasks([d], ["sas"], budgets={"sas": 3000})
    st = ResultStore(tmp_path / "r.parquet")
    st.append([_row(tasks[0].key), _row(tasks[2].key)])
    ran = []
    monkeypatch.setattr(runner, "start_ray", lambda *a, **k: None)
    monkeypatch.setitem(sys.modules, "ray", _FakeRay(ran))
    monkeypatch.setattr(runner, "_lost_errors", lambda: ())
    with open(os.devnull, "w") as devnull:
        prog = runner.run_tasks(tasks, st, out=devnull)
    assert sorted(ran) == sorted([tasks[1].key, tasks[3].key])
    assert (prog.skipped, prog.done) == (2, 2)
    keys = pq.read_table(st.path).column("task_key").to_pylist()
    assert sorted(keys) == sorted(t.key for t in tasks)


def _fake_runner(monkeypatch):
    ran = []
    monkeypatch.setattr(runner, "start_ray", lambda *a, **k: None)
    monkeypatch.setitem(sys.modules, "ray", _FakeRay(ran))
    monkeypatch.setattr(runner, "_lost_errors", lambda: ())
    return ran


def test_resume_reruns_rows_of_another_code_version(tmp_path, monkeypatch):
    """A row made by other code is not reused (the task runs again, both rows are kept and
    the summary picks this version's); --resume-any-version reuses it."""
    d = tmp_path / "layouts"
    write_layouts(d, generate("paper", 2, seed=4))
    tasks = make_tasks([d], ["sas"], budgets={"sas": 3000})
    st = ResultStore(tmp_path / "r.parquet")
    st.append([_row(tasks[0].key), _row(tasks[1].key, code_version=OLD, p_h=0.9),
               _row(tasks[2].key, code_version=None)])  # a row older than the column
    ran = _fake_runner(monkeypatch)
    with open(os.devnull, "w") as devnull:
        prog = runner.run_tasks(tasks, st, out=devnull, any_version=True)
    assert sorted(ran) == [tasks[3].key] and prog.skipped == 3
    ran.clear()
    with open(os.devnull, "w") as devnull:
        prog = runner.run_tasks(tasks, st, out=devnull)
    assert sorted(ran) == sorted([tasks[1].key, tasks[2].key]) and prog.skipped == 2
    rows = st.read().to_pylist()
    assert len(rows) == 6  # the old rows are kept beside the new ones
    want = {t.key: version.code_version() for t in tasks}
    picked = pick_rows(rows, want)
    assert sorted(r["task_key"] for r in picked) == sorted(want)
    assert {r["code_version"] for r in picked} == {version.code_version()}
    # any version: this version's row where there is one, else the most recent other one
    st2 = [_row("a|x", code_version=OLD, finished_at=1.0),
           _row("a|x", code_version="0.0.2+111111111111", finished_at=2.0),
           _row("b|x"), _row("b|x", code_version=OLD, finished_at=9e9)]
    picked = pick_rows(st2, {"a|x": version.code_version(), "b|x": version.code_version()},
                       any_version=True)
    assert [(r["task_key"], r["code_version"]) for r in picked] == [
        ("a|x", "0.0.2+111111111111"), ("b|x", version.code_version())]


def test_the_summary_holds_the_rows_this_run_made_whatever_their_version(tmp_path, monkeypatch,
                                                                        capsys):
    """A worker whose code changed after the command started (another version) still gives
    the rows of this run's summary; the next run does not reuse them."""
    import json

    from stealth_onboard.cli import main

    d = tmp_path / "layouts"
    write_layouts(d, generate("paper", 2, seed=4))
    ran = _fake_runner(monkeypatch)
    monkeypatch.setattr(_FakeRay, "version", OLD)
    argv = ["campaign", str(d), "--algorithms", "sas", "--situations", "original",
            "--out", str(tmp_path / "r.parquet"), "--json"]
    assert main(argv) == 0
    assert len(ran) == 2 and json.loads(capsys.readouterr().out)["rows"] == 2
    assert main(argv) == 0
    assert len(ran) == 4  # the OLD rows were made again


def test_code_version_follows_the_planning_source_only(tmp_path):
    root = tmp_path / "proj"
    for rel in ("stealth_onboard/planning/sas.py", "stealth_onboard/physics/rcs.py",
                "stealth_onboard/campaign/tasks.py", "stealth_onboard/campaign/summary.py",
                "sim/replay.py"):
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(f"# {rel}\n")
    h = version.source_hash(version.COMPARE_SOURCES, root)
    r = version.source_hash(version.REPLAY_SOURCES, root)
    (root / "stealth_onboard/campaign/summary.py").write_text("# the summary changed\n")
    assert version.source_hash(version.COMPARE_SOURCES, root) == h  # not a row's source
    (root / "sim/replay.py").write_text("# the replay changed\n")
    assert version.source_hash(version.COMPARE_SOURCES, root) == h
    assert version.source_hash(version.REPLAY_SOURCES, root) != r
    (root / "stealth_onboard/planning/sas.py").write_text("# a planner changed\n")
    assert version.source_hash(version.COMPARE_SOURCES, root) != h
    assert version.code_version().startswith(version.__version__ + "+")


class _Ref:
    def __init__(self, row):
        self.row = row


class _FakeRay:
    """Just enough of the ``ray`` module for :func:`runner.run_tasks`: tasks run at once."""

    class exceptions:
        class RayError(Exception):
            pass

    version = None  # the code version of the rows it makes (None: this process's)

    def __init__(self, ran):
        self.ran = ran

    def remote(self, **_):
        def wrap(fn):
            fake = self

            class R:
                @staticmethod
                def remote(task):
                    fake.ran.append(task.key)
                    return _Ref({"task_key": task.key, "status": "ok",
                                 "code_version": fake.version or version.code_version(),
                                 "algorithm": task.algorithm, "situation": task.situation})
            return R
        return wrap

    def cluster_resources(self):
        return {"CPU": 2}

    def wait(self, refs, num_returns=1, timeout=None):
        return refs[:num_returns], refs[num_returns:]

    def get(self, ref):
        return ref.row

    def shutdown(self):
        pass
