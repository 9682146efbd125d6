"""Keep numba's on-disk cache of the planning kernels in step with their sources.

numba checks a cached function against its own source file only, not against the functions
it calls or inlines from other modules, nor the module constants compiled into it: a kernel
of planning/_search_kernel.py stayed compiled with the old planning/_cost_kernel.py after
that file changed, and priced edges with the old code. So the sources of every package whose
modules define kernels (``physics``, ``planning``) are hashed together at import, and when the
hash differs from the one stamped beside the cache, that cache is removed: the kernels compile
again once and the new stamp is written.

Only numba's default in-tree cache (``__pycache__`` beside the sources) is handled; with
``NUMBA_CACHE_DIR`` set, that folder is the user's to manage. A read-only install is left
alone (its sources cannot change under it).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1]
KERNEL_PACKAGES = ("physics", "planning")
STAMP = "stealth-onboard-kernels.sha256"
CACHE_SUFFIXES = (".nbi", ".nbc")


def sources_digest(package: Path = PACKAGE) -> str:
    """SHA-256 over the names and bytes of the kernel packages' .py files, in sorted order."""
    h = hashlib.sha256()
    for sub in KERNEL_PACKAGES:
        for path in sorted((package / sub).glob("*.py")):
            h.update(f"{sub}/{path.name}\0".encode())
            h.update(path.read_bytes())
            h.update(b"\0")
    return h.hexdigest()


def drop_stale(package: Path = PACKAGE) -> list[Path]:
    """Remove the kernel packages' numba cache files if their sources changed since it was
    stamped; return the files removed. Never raises: a cache that cannot be checked or
    cleaned is left to numba (at worst it compiles again)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return []
    try:
        digest = sources_digest(package)
    except OSError:
        return []
    removed: list[Path] = []
    for sub in KERNEL_PACKAGES:
        cache = package / sub / "__pycache__"
        stamp = cache / STAMP
        try:
            if stamp.read_text().strip() == digest:
                continue
        except OSError:
            pass  # no stamp yet: whatever cache is there is of unknown sources
        try:
            cache.mkdir(exist_ok=True)
            for f in cache.iterdir():
                if f.suffix in CACHE_SUFFIXES:
                    f.unlink(missing_ok=True)
                    removed.append(f)
            tmp = cache / f"{STAMP}.{os.getpid()}"
            tmp.write_text(digest + "\n")
            tmp.replace(stamp)
        except OSError:
            continue  # read-only or vanished: numba keeps its own rules there
    return removed
