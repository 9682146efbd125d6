"""Third-party MAVLink peers the tests run against (MAVProxy, MAVSDK), found from the running
interpreter's environment. A missing peer skips its tests on a developer's machine and fails
them under CI (``CI`` set), where the README's test command installs every peer."""

from __future__ import annotations

import importlib
import os
import shutil
import sys
from pathlib import Path
from types import ModuleType

import pytest


def _missing(what: str, module_level: bool = False) -> None:
    why = f"{what} is not installed in this Python environment ({sys.prefix})"
    if os.environ.get("CI"):
        pytest.fail(f"{why}; CI installs every test peer (README, Quick start)")
    pytest.skip(why, allow_module_level=module_level)


def executable(name: str) -> Path:
    """The script ``name`` (e.g. ``mavproxy.py``) beside the running interpreter, else on PATH."""
    beside = Path(sys.executable).parent / name
    if beside.exists():
        return beside
    found = shutil.which(name)
    if found is None:
        _missing(name)
    return Path(found)


def module(name: str, module_level: bool = False) -> ModuleType:
    """The module ``name`` (e.g. ``mavsdk``), imported; ``module_level`` when called at a test
    module's top (the whole module is skipped)."""
    try:
        return importlib.import_module(name)
    except ImportError:
        _missing(f"the Python package {name!r}", module_level)
        raise  # not reached: _missing skips or fails
