"""The campaign's results: a Parquet dataset folder (``--out X.parquet``), one row per task.

Rows are written as they come: each flush is one small part file, written under a hidden
name and renamed into place (``os.replace``), so a crash loses only the rows not yet flushed
and never leaves half a file where a reader looks (pyarrow skips names starting with "." or
"_"). :meth:`ResultStore.compact` rewrites the parts as one at the end of a run. The folder
reads back as one table with ``pyarrow.parquet.read_table(X)``, ``pandas.read_parquet(X)`` or
``polars.read_parquet(X + "/*.parquet")``. A task may have rows of several code versions (the
``code_version`` column: campaign/version.py); :meth:`ResultStore.read` drops duplicates of a
(task key, code version) pair (possible only after a crash inside compaction), keeping the
first, and :func:`pick_rows` chooses one row per task for a summary.

One campaign writes a folder at a time: a ``.lock`` file holds the writer's PID.
"""

from __future__ import annotations

import contextlib
import os
import time
import uuid
from pathlib import Path

import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq

SCHEMA = pa.schema([
    ("task_key", pa.string()),
    ("code_version", pa.string()),
    ("layout", pa.string()),
    ("layout_file", pa.string()),
    ("layout_sha256", pa.string()),
    ("family", pa.string()),
    ("algorithm", pa.string()),
    ("situation", pa.string()),
    ("seed", pa.int64()),
    ("budget", pa.int64()),
    ("deadline_s", pa.float64()),
    ("status", pa.string()),
    ("error", pa.string()),
    ("success", pa.bool_()),
    ("n_radars", pa.int64()),
    ("n_popups", pa.int64()),
    ("region_x_km", pa.float64()),
    ("region_y_km", pa.float64()),
    ("straight_km", pa.float64()),
    ("speed_km_h", pa.float64()),
    ("bank_deg", pa.float64()),
    ("r_min_km", pa.float64()),
    ("distance_km", pa.float64()),
    ("p_h", pa.float64()),
    ("p_h_unreplanned", pa.float64()),
    ("runtime_s", pa.float64()),
    ("replan_s", pa.float64()),
    ("reached_goal", pa.bool_()),
    ("n_violations", pa.int64()),
    ("violations", pa.string()),
    ("n_replans", pa.int64()),
    ("n_calls", pa.int64()),
    ("statuses", pa.string()),
    ("n_cut", pa.int64()),
    ("expansions", pa.int64()),
    ("stopped", pa.string()),
    ("route", pa.string()),
    # lock-step replay rows (situation "replay"; null in compare's rows)
    ("uploads_ok", pa.int64()),
    ("uploads_failed", pa.int64()),
    ("flight_time_s", pa.float64()),
    ("max_roll_deg", pa.float64()),
    ("reports_rejected", pa.int64()),
    ("daemon_exit_code", pa.int64()),
    ("popups", pa.string()),
    ("cycle_p50_ms", pa.float64()),
    ("cycle_p99_ms", pa.float64()),
    ("cycle_max_ms", pa.float64()),
    ("over_budget_cycles", pa.int64()),
    ("lockstep_steps", pa.int64()),
    ("wall_s", pa.float64()),
    ("host", pa.string()),
    ("pid", pa.int64()),
    ("finished_at", pa.float64()),
    ("lost_workers", pa.int64()),
])
COLUMNS = tuple(SCHEMA.names)


class StoreError(ValueError):
    """The results path cannot be used (a file that is not a results folder, locked)."""


def rows_to_table(rows: list[dict]) -> pa.Table:
    """Rows (dicts; missing columns are null, unknown ones an error) as a table of SCHEMA."""
    for r in rows:
        extra = set(r) - set(COLUMNS)
        if extra:
            raise StoreError(f"row {r.get('task_key')!r} has unknown columns {sorted(extra)}")
    return pa.Table.from_pylist([{c: r.get(c) for c in COLUMNS} for r in rows], schema=SCHEMA)


class ResultStore:
    """A results folder: :meth:`append` rows, :meth:`keys` done, :meth:`read` them all."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if self.path.exists() and not self.path.is_dir():
            raise StoreError(f"{self.path}: exists and is not a campaign results folder "
                             "(campaign writes a Parquet dataset folder here)")
        self._lock: Path | None = None

    # --- writer's lock ------------------------------------------------------------------------
    def lock(self) -> None:
        """Make the folder and take its lock; StoreError if a live process holds it."""
        self.path.mkdir(parents=True, exist_ok=True)
        lock = self.path / ".lock"
        for _ in range(2):
            try:
                fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                try:
                    pid = int(lock.read_text().strip() or "0")
                except (OSError, ValueError):
                    pid = 0
                if pid and _alive(pid):
                    raise StoreError(f"{self.path}: in use by another campaign (PID {pid}); "
                                     f"remove {lock} if that process is gone") from None
                lock.unlink(missing_ok=True)  # a stale lock of a dead writer
                continue
            with os.fdopen(fd, "w") as f:
                f.write(str(os.getpid()))
            self._lock = lock
            return
        raise StoreError(f"{self.path}: could not take the lock {lock}")

    def unlock(self) -> None:
        if self._lock is not None:
            self._lock.unlink(missing_ok=True)
            self._lock = None

    # --- reading ------------------------------------------------------------------------------
    def parts(self) -> list[Path]:
        if not self.path.is_dir():
            return []
        return sorted(p for p in self.path.glob("*.parquet") if p.is_file())

    def read(self) -> pa.Table:
        """Every row stored, one per (task key, code version) (the first of any duplicates);
        rows written before the code_version column existed have it null."""
        parts = self.parts()
        if not parts:
            return SCHEMA.empty_table()
        table = ds.dataset([str(p) for p in parts], schema=SCHEMA, format="parquet").to_table()
        keys = list(zip(table.column("task_key").to_pylist(),
                        table.column("code_version").to_pylist(), strict=True))
        seen: set = set()
        first = [i for i, k in enumerate(keys) if not (k in seen or seen.add(k))]
        return table if len(first) == len(keys) else table.take(first)

    def keys(self) -> set[str]:
        """Task keys with a row (of any code version)."""
        return set(self.key_versions())

    def key_versions(self) -> dict[str, set]:
        """Task key -> the code versions it has rows of (None: a row older than the column)."""
        parts = self.parts()
        if not parts:
            return {}
        t = ds.dataset([str(p) for p in parts], schema=SCHEMA, format="parquet").to_table(
            columns=["task_key", "code_version"])
        out: dict[str, set] = {}
        for k, v in zip(t.column("task_key").to_pylist(), t.column("code_version").to_pylist(),
                        strict=True):
            out.setdefault(k, set()).add(v)
        return out

    # --- writing ------------------------------------------------------------------------------
    def append(self, rows: list[dict]) -> Path | None:
        """Write ``rows`` as a new part file (atomically); None when there are none."""
        if not rows:
            return None
        self.path.mkdir(parents=True, exist_ok=True)
        return self._write(rows_to_table(rows))

    def _write(self, table: pa.Table) -> Path:
        name = f"part-{time.time_ns():020d}-{uuid.uuid4().hex[:8]}.parquet"
        tmp = self.path / f".{name}.tmp"
        pq.write_table(table, tmp, compression="zstd")
        os.replace(tmp, self.path / name)
        return self.path / name

    def compact(self) -> None:
        """The parts as one file: the new one is in place before the old ones go, so a crash
        in between leaves duplicates (dropped by :meth:`read`), never a loss."""
        parts = self.parts()
        if len(parts) <= 1:
            return
        self._write(self.read())
        for p in parts:
            with contextlib.suppress(FileNotFoundError):
                p.unlink()


def pick_rows(rows: list[dict], versions: dict[str, str], any_version: bool = False
              ) -> list[dict]:
    """One row per task of ``versions`` (task key -> the code version wanted), in the order
    of ``rows``: the row of that version; with ``any_version``, failing that, the task's most
    recent row of another version (by ``finished_at``)."""
    best: dict[str, dict] = {}
    for r in rows:
        k = r["task_key"]
        if k not in versions:
            continue
        if r.get("code_version") == versions[k]:
            best[k] = r
        elif any_version:
            old = best.get(k)
            if old is None or (old.get("code_version") != versions[k]
                               and (r.get("finished_at") or 0) > (old.get("finished_at") or 0)):
                best[k] = r
    chosen = {id(r) for r in best.values()}
    return [r for r in rows if id(r) in chosen]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
