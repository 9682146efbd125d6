"""The kernels' numba cache is dropped when any kernel package's source changes (numba itself
checks only each cached function's own file, not the helpers it inlines from others)."""

from __future__ import annotations

from stealth_onboard.physics._kernel_cache import STAMP, drop_stale


def _tree(tmp_path):
    for sub in ("physics", "planning"):
        (tmp_path / sub / "__pycache__").mkdir(parents=True)
    (tmp_path / "physics" / "kernel.py").write_text("X = 1\n")
    (tmp_path / "planning" / "_search_kernel.py").write_text("Y = 2\n")
    return tmp_path


def _cached(pkg):
    files = []
    for sub in ("physics", "planning"):
        f = pkg / sub / "__pycache__" / f"{sub}.fn-10.py311.nbi"
        f.write_text("index")
        (pkg / sub / "__pycache__" / f"{sub}.fn-10.py311.1.nbc").write_text("code")
        (pkg / sub / "__pycache__" / "other.cpython-311.pyc").write_text("pyc")
        files.append(f)
    return files


def test_a_cache_of_unknown_or_changed_sources_is_dropped_and_a_current_one_kept(
        tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    pkg = _tree(tmp_path)
    _cached(pkg)
    # no stamp yet: the cache is of unknown sources
    assert len(drop_stale(pkg)) == 4
    assert (pkg / "planning" / "__pycache__" / STAMP).exists()
    assert (pkg / "planning" / "__pycache__" / "other.cpython-311.pyc").exists()
    index = _cached(pkg)
    assert drop_stale(pkg) == []  # the same sources: kept
    assert all(f.exists() for f in index)
    # a helper in the other package changed (as _cost_kernel.py under _search_kernel.py)
    (pkg / "physics" / "kernel.py").write_text("X = 3\n")
    assert sorted(p.name for p in drop_stale(pkg)) == sorted(
        [f.name for f in index] + [f.name.replace(".nbi", ".1.nbc") for f in index])
    assert not any(f.exists() for f in index)
    _cached(pkg)
    (pkg / "planning" / "new_module.py").write_text("Z = 4\n")  # a new file counts too
    assert len(drop_stale(pkg)) == 4


def test_a_numba_cache_dir_of_the_users_is_left_alone(tmp_path, monkeypatch):
    pkg = _tree(tmp_path)
    index = _cached(pkg)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "elsewhere"))
    assert drop_stale(pkg) == []
    assert all(f.exists() for f in index)
