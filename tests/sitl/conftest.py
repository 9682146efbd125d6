"""ArduPlane SITL tests: the binary, or a clear skip (an error under CI=true, where the SITL
tests must run)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from sim.ardupilot import BIN_ENV, resolve_binary


@pytest.fixture(scope="session")
def arduplane_bin() -> Path:
    path = resolve_binary()
    if path.is_file() and os.access(path, os.X_OK):
        return path
    why = (f"ArduPlane SITL binary not found or not executable at {path} (give it with "
           f"{BIN_ENV})")
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(f"{why}; CI=true: the ArduPlane tests must run in CI")
    pytest.skip(why)
