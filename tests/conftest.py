"""Fixtures shared by every test: free loopback ports, a private dialect cache.

Every MAVLink peer a test needs is started by the test itself, on 127.0.0.1 only."""

from __future__ import annotations

import os
import socket
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from hypothesis import settings

# Property-based tests run the same pseudo-random examples on every run, so CI cannot pass or
# fail on the luck of the draw (a test's "not vacuous" checks count what the draw covered).
# HYPOTHESIS_PROFILE=explore draws fresh examples, for hunting new failures by hand.
settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False, max_examples=1000)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

_issued: set[int] = set()


def _free_udp_port() -> int:
    """A UDP port on 127.0.0.1 nobody uses now (and not handed out before in this run)."""
    while True:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        if port not in _issued:
            _issued.add(port)
            return port


@pytest.fixture
def free_udp_port() -> Callable[[], int]:
    """Call it for each port you need: ``port = free_udp_port()``."""
    return _free_udp_port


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


# Folders whose every test starts processes (vehicles, daemons, autopilots): marked ``sil`` so
# that ``pytest -m "not sil"`` is the quick unit run. Multi-process tests elsewhere carry
# ``@pytest.mark.sil`` themselves.
_SIL_FOLDERS = ("sil", "sitl")


def pytest_collection_modifyitems(config, items):
    root = Path(__file__).resolve().parent
    for item in items:
        try:
            folder = Path(item.fspath).resolve().relative_to(root).parts[0]
        except ValueError:
            continue
        if folder in _SIL_FOLDERS:
            item.add_marker(pytest.mark.sil)
