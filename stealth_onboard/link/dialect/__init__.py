"""Our private MAVLink dialect, and the one place the project imports pymavlink.

``stealth_onboard.xml`` (beside this file) extends MAVLink's common.xml with THREAT_REPORT and
the lock-step messages. :func:`load_dialect` generates its pymavlink module with mavgen at first
use into the cache of :mod:`.cache` and imports it; :func:`open_mavfile` opens a pymavlink
connection (or a telemetry log) with that dialect attached to it alone, so pymavlink's
process-global dialect switch is never used.
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import threading
from pathlib import Path
from types import ModuleType
from typing import Any

os.environ["MAVLINK20"] = "1"  # before pymavlink picks its default dialect

import pymavlink
from pymavlink import mavutil
from pymavlink.generator import mavgen, mavparse

from stealth_onboard.link.dialect import cache
from stealth_onboard.link.errors import DialectError

__all__ = ["load_dialect", "open_mavfile", "support_xmls"]

log = logging.getLogger(__name__)

_SUPPORT_XMLS = ("common.xml", "standard.xml", "minimal.xml")
_dialect_lock = threading.Lock()
_dialects: dict[Path, ModuleType] = {}


def support_xmls() -> list[Path]:
    """common.xml, standard.xml and minimal.xml as shipped in the installed pymavlink wheel."""
    base = Path(pymavlink.__file__).parent / "dialects" / "v20"
    paths = [base / name for name in _SUPPORT_XMLS]
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        raise DialectError(f"pymavlink ships no {', '.join(missing)}")
    return paths


def mavgen_python(xml: Path, out_py: Path) -> None:
    """Run pymavlink's mavgen (Python 3, MAVLink 2) on ``xml``; its chatter goes to the log."""
    opts = mavgen.Opts(
        str(out_py),
        wire_protocol=mavparse.PROTOCOL_2_0,
        language="Python3",
        validate=True,
        strict_units=False,
    )
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
        ok = mavgen.mavgen(opts, [str(xml)])
    log.debug("mavgen output:\n%s", out.getvalue())
    if not ok:
        raise DialectError(f"mavgen failed on {xml}:\n{out.getvalue()[-2000:]}")


def load_dialect(root: Path | None = None) -> ModuleType:
    """The generated pymavlink module of our dialect (generated into the cache on first use).

    ``root`` overrides the cache root (default ``$STEALTH_ONBOARD_CACHE`` or
    ``~/.cache/stealth-onboard``).
    """
    with _dialect_lock:
        py = cache.ensure_generated(mavgen_python, support_xmls(), root=root)
        if py not in _dialects:
            _dialects[py] = cache.load_module(py)
        return _dialects[py]


def open_mavfile(
    device: str,
    dialect: ModuleType,
    *,
    source_system: int = 255,
    source_component: int = 0,
    **kwargs: Any,
) -> Any:
    """``pymavlink.mavutil.mavlink_connection(device, ...)`` speaking ``dialect``, MAVLink 2.

    The dialect is attached to this connection only; robust parsing is on (bad frames come
    back as BAD_DATA) and the automatic protocol switch on the first byte is off (it would
    replace the dialect). Other keywords go to ``mavlink_connection``; ``OSError`` passes up.
    """
    mf = mavutil.mavlink_connection(
        device, source_system=source_system, source_component=source_component, **kwargs
    )
    mf.mav = dialect.MAVLink(mf, srcSystem=source_system, srcComponent=source_component)
    mf.mav.robust_parsing = True
    mf.robust_parsing = True
    mf.first_byte = False
    mf.WIRE_PROTOCOL_VERSION = "2.0"
    return mf
