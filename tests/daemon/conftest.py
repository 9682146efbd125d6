"""Fixtures for the daemon tests: a private dialect cache (only the link-level fuzz test needs
the dialect; every socket is on 127.0.0.1)."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest


@pytest.fixture(scope="session", autouse=True)
def _dialect_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """Generate the dialect into a per-run cache, not the user's home."""
    old = os.environ.get("STEALTH_ONBOARD_CACHE")
    os.environ["STEALTH_ONBOARD_CACHE"] = str(tmp_path_factory.mktemp("cache"))
    yield
    if old is None:
        os.environ.pop("STEALTH_ONBOARD_CACHE", None)
    else:
        os.environ["STEALTH_ONBOARD_CACHE"] = old
