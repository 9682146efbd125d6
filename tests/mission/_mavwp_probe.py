"""Load (and optionally re-save) a QGC WPL file with pymavlink's ``mavwp``, in its own process.

pymavlink picks MAVLink 1 or 2 once per process, from the environment at the first import of
``mavutil``, and ``mavwp.MAVWPLoader`` builds MAVLink 1 MISSION_ITEMs. In a test run that has
already imported ``mavutil`` for MAVLink 2 (the link and SITL tests do) the loader would fail for
reasons that have nothing to do with our files, so every check of a file against ``mavwp`` runs
in a fresh interpreter with MAVLink 1, as a ground-station tool loading it would.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

_CODE = """
import json, sys
from pymavlink import mavwp
loader = mavwp.MAVWPLoader()
n = loader.load(sys.argv[1])
if len(sys.argv) > 2:
    loader.save(sys.argv[2])
keys = ("seq", "frame", "command", "current", "autocontinue",
        "param1", "param2", "param3", "param4", "x", "y", "z")
print(json.dumps({"count": n,
                  "items": [{k: getattr(loader.wp(i), k) for k in keys} for i in range(n)]}))
"""


def mavwp_load(path: Path, save_to: Path | None = None) -> tuple[int, list[dict]]:
    """(what ``MAVWPLoader.load`` returned, each loaded item's fields as a dict)."""
    env = {k: v for k, v in os.environ.items() if k != "MAVLINK20"}
    args = [sys.executable, "-c", _CODE, str(path)] + ([str(save_to)] if save_to else [])
    out = subprocess.run(args, capture_output=True, text=True, timeout=60, env=env)
    assert out.returncode == 0, f"mavwp failed on {path}:\n{out.stderr}"
    data = json.loads(out.stdout)
    return data["count"], data["items"]
