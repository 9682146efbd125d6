"""The Parquet results folder: round trip (pyarrow, pandas), resume, compaction, the lock."""

import os
import subprocess
import sys

import pandas as pd
import pyarrow.parquet as pq
import pytest

from stealth_onboard.campaign import runner
from stealth_onboard.campaign.store import COLUMNS, ResultStore, StoreError, rows_to_table
from stealth_onboard.campaign.tasks import make_tasks, run_task
from stealth_onboard.layouts import generate, write_layouts


def _row(key, **kw):
    r = {"task_key": key, "layout": key.split("|")[0], "algorithm": "sas",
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


class _Ref:
    def __init__(self, row):
        self.row = row


class _FakeRay:
    """Just enough of the ``ray`` module for :func:`runner.run_tasks`: tasks run at once."""

    class exceptions:
        class RayError(Exception):
            pass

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
