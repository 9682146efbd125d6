"""A sim process whose parent is killed (a test runner killed before its clean-up) ends by
itself instead of flying on."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading

import psutil
import pytest

from stealth_onboard.clock import MONOTONIC
from tests.sim._sim_helpers import SIM_SCENARIO

pytestmark = pytest.mark.sil  # starts processes (see tests/conftest.py)

PARENT = """
import subprocess, sys, threading
child = subprocess.Popen([sys.executable, "-m", "sim", *sys.argv[1:]])
print(child.pid, flush=True)
threading.Event().wait(600)
"""


@pytest.mark.parametrize("command", ["vehicle", "threats"])
def test_a_sim_process_ends_when_its_parent_is_killed(free_udp_port, command):
    args = [command, "--scenario", str(SIM_SCENARIO), "--connect",
            f"udpout:127.0.0.1:{free_udp_port()}"]
    parent = subprocess.Popen([sys.executable, "-c", PARENT, *args], stdout=subprocess.PIPE,
                              text=True)
    child = None
    try:
        child = psutil.Process(int(parent.stdout.readline()))
        # up and running (its link open), not still starting Python: the parent it watches
        # is the one it was started by
        deadline = MONOTONIC.now() + 60.0
        while not child.net_connections(kind="udp") and MONOTONIC.now() < deadline:
            threading.Event().wait(0.1)
        assert child.net_connections(kind="udp"), "the sim process never opened its link"
        parent.send_signal(signal.SIGKILL)
        parent.wait(10)
        child.wait(60)  # generous: it notices within a second, then stops cleanly
    finally:
        if parent.poll() is None:
            parent.kill()
        if child is not None and child.is_running():
            child.kill()
