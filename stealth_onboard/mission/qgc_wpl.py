"""The plain-text ``QGC WPL 110`` mission format (MAVProxy ``wp load``, Mission Planner, QGC).

A header line ``QGC WPL 110``, then one item a line, 12 tab-separated fields::

    INDEX CURRENT_WP COORD_FRAME COMMAND PARAM1 PARAM2 PARAM3 PARAM4 LAT LON ALT AUTOCONTINUE

The format carries no mission type: a file is a mission, or (for MAVProxy's ``fence load``) a
fence. Latitude and longitude are written with 8 decimals (about 1 mm; pymavlink's own writer
uses 6, about 10 cm, which is why this module writes its own). Other numbers are written in
the shortest form that reads back to the same float, so a file read back gives the same items.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from pathlib import Path

from .files import MissionFileError, atomic_write_text, read_text_file
from .items import MISSION_TYPE_MISSION, MissionItem, altitude_reference

__all__ = ["FIELDS", "HEADER", "format_wpl", "parse_wpl", "read_wpl", "write_wpl"]

HEADER = "QGC WPL 110"
FIELDS = ("INDEX", "CURRENT_WP", "COORD_FRAME", "COMMAND", "PARAM1", "PARAM2", "PARAM3",
          "PARAM4", "LAT", "LON", "ALT", "AUTOCONTINUE")
LATLON_DECIMALS = 8


def _num(x: float) -> str:
    return repr(float(x))


def _coord(x: float, is_global: bool) -> str:
    x = float(x)
    return f"{x:.{LATLON_DECIMALS}f}" if is_global and math.isfinite(x) else repr(x)


def format_wpl(items: Iterable[MissionItem]) -> str:
    """The text of a QGC WPL 110 file for ``items`` (in the order given, which must be their
    ``seq`` order 0, 1, ...)."""
    lines = [HEADER]
    for i, it in enumerate(items):
        if it.seq != i:
            raise ValueError(f"item {i} has seq {it.seq}: items must be numbered 0, 1, ... "
                             "in order")
        is_global = altitude_reference(it.frame) is not None
        lines.append("\t".join((
            str(int(it.seq)), str(int(bool(it.current))), str(int(it.frame)),
            str(int(it.command)), _num(it.param1), _num(it.param2), _num(it.param3),
            _num(it.param4), _coord(it.lat_deg, is_global), _coord(it.lon_deg, is_global),
            _num(it.alt_m), str(int(bool(it.autocontinue))))))
    return "\n".join(lines) + "\n"


def write_wpl(path: str | Path, items: Iterable[MissionItem]) -> Path:
    """Write ``items`` as a QGC WPL 110 file, atomically (see :func:`.files.atomic_write_text`)."""
    return atomic_write_text(path, format_wpl(items))


def read_wpl(path: str | Path, mission_type: int = MISSION_TYPE_MISSION
             ) -> tuple[MissionItem, ...]:
    """Read and validate a QGC WPL 110 file. Every problem raises :class:`MissionFileError`
    naming the file, the line and the field. ``mission_type`` is given to every item (the
    format has no such field)."""
    path = Path(path)
    text = read_text_file(path, "QGC WPL 110 file")
    return parse_wpl(text, str(path), mission_type)


class _Line:
    def __init__(self, source: str, number: int, fields: list[str]):
        self.source, self.line_no, self.fields = source, number, fields

    def error(self, name: str, expected: str, got=None) -> MissionFileError:
        return MissionFileError(self.source, name, expected, got, line=self.line_no)

    def integer(self, index: int, lo: int, hi: int) -> int:
        raw = self.fields[index]
        try:
            value = int(raw)
        except ValueError:
            value = None
        if value is None or not lo <= value <= hi:
            raise self.error(FIELDS[index], f"an integer in [{lo}, {hi}]", raw)
        return value

    def number(self, index: int, lo: float = -math.inf, hi: float = math.inf,
               allow_nan: bool = True) -> float:
        raw = self.fields[index]
        try:
            value = float(raw)
        except ValueError:
            value = None
        if value is None or (math.isnan(value) and not allow_nan) or (
                not math.isnan(value) and not lo <= value <= hi) or math.isinf(value):
            what = "a number" if math.isinf(lo) else f"a number in [{lo:g}, {hi:g}]"
            raise self.error(FIELDS[index], what, raw)
        return value


def parse_wpl(text: str, source: str = "<string>", mission_type: int = MISSION_TYPE_MISSION
              ) -> tuple[MissionItem, ...]:
    """Items from the text of a QGC WPL 110 file; ``source`` names it in errors."""
    lines = text.splitlines()
    if not lines or lines[0].strip() != HEADER:
        raise MissionFileError(source, "header", f"first line {HEADER!r}",
                               lines[0].strip() if lines else "", line=1)
    items: list[MissionItem] = []
    for number, raw in enumerate(lines[1:], start=2):
        stripped = raw.strip()
        if not stripped or stripped.startswith("#"):
            continue
        fields = stripped.split()
        if len(fields) != len(FIELDS):
            raise MissionFileError(source, "", f"{len(FIELDS)} tab-separated fields "
                                   f"({' '.join(FIELDS)})", got=len(fields), line=number)
        ln = _Line(source, number, fields)
        seq = ln.integer(0, 0, 65535)
        if seq != len(items):
            raise ln.error("INDEX", f"{len(items)} (items numbered 0, 1, ... in order)",
                           fields[0])
        frame = ln.integer(2, 0, 255)
        is_global = altitude_reference(frame) is not None
        lat = ln.number(8, -90.0, 90.0, allow_nan=False) if is_global else ln.number(8)
        lon = ln.number(9, -180.0, 180.0, allow_nan=False) if is_global else ln.number(9)
        items.append(MissionItem(
            seq=seq, current=bool(ln.integer(1, 0, 1)), frame=frame,
            command=ln.integer(3, 0, 65535),
            param1=ln.number(4), param2=ln.number(5), param3=ln.number(6), param4=ln.number(7),
            lat_deg=lat, lon_deg=lon, alt_m=ln.number(10, allow_nan=not is_global),
            autocontinue=bool(ln.integer(11, 0, 1)), mission_type=int(mission_type)))
    return tuple(items)
