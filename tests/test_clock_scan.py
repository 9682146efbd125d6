"""One clock: nothing in stealth_onboard/ or sim/ reads ``time.*`` for a decision.

Every timed decision reads an injected clock (``stealth_onboard.clock``). The source is
scanned token by token (strings and comments do not count) for ``time.monotonic``,
``time.time``, ``time.time_ns``, ``time.perf_counter``, ``time.sleep`` and
``time.process_time``. Allowed:

- the clock modules themselves (``stealth_onboard/clock.py``, ``sim/clock.py``);
- a line that says why wall time is right there with a ``# wall: <reason>`` comment (the
  real-time sim's loop pauses, a warm-up's cost reported);
- the files in :data:`COUNTED`, with exactly that many reads each and the reason: a new read
  there fails too.

A new read anywhere else fails this test: use the injected clock, or ``clock.wall_s`` /
``clock.unix_s`` to report a duration or stamp a record.
"""

from __future__ import annotations

import io
import re
import tokenize
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NAMES = {"monotonic", "time", "time_ns", "perf_counter", "sleep", "process_time"}
_IN_FSTRING = re.compile(r"\{[^}]*\btime\.(" + "|".join(sorted(NAMES)) + r")\b")
CLOCK_MODULES = {"stealth_onboard/clock.py", "sim/clock.py"}
COUNTED = {
    # ArduPlane SITL runs in real time: its waits are on the autopilot's clock, bounded in wall
    # time (a SITL that stops answering)
    "sim/ardupilot.py": 5,
    # the campaign reports task wall times, progress rates and record stamps; its planning
    # budgets count expansions
    "stealth_onboard/campaign/runner.py": 7,
    "stealth_onboard/campaign/store.py": 1,
    "stealth_onboard/campaign/tasks.py": 3,
}


def reads(path: Path) -> list[tuple[int, str, bool]]:
    """(line, ``time.<name>``, marked ``# wall:``) for every read in ``path``'s code."""
    toks = list(tokenize.generate_tokens(io.StringIO(path.read_text()).readline))
    marked = {t.start[0] for t in toks if t.type == tokenize.COMMENT
              and t.string.lstrip("# ").startswith("wall:")}
    out = []
    for t in toks:  # Python 3.11 gives an f-string as one token: its fields are code too
        if t.type == tokenize.STRING and "f" in t.string.split("'")[0].split('"')[0].lower():
            out += [(t.start[0], f"time.{m}", t.start[0] in marked)
                    for m in _IN_FSTRING.findall(t.string)]
    for a, b, c in zip(toks, toks[1:], toks[2:], strict=False):
        if (a.type == tokenize.NAME and a.string == "time" and b.string == "."
                and c.type == tokenize.NAME and c.string in NAMES):
            out.append((a.start[0], f"time.{c.string}", a.start[0] in marked))
    return out


def offenders() -> list[str]:
    bad = []
    for top in ("stealth_onboard", "sim"):
        for path in sorted((ROOT / top).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            if rel in CLOCK_MODULES:
                continue
            found = [r for r in reads(path) if not r[2]]
            if rel in COUNTED:
                if len(found) != COUNTED[rel]:
                    bad.append(f"{rel}: {len(found)} wall-time reads, {COUNTED[rel]} allowed "
                               f"(lines {[r[0] for r in found]})")
                continue
            bad += [f"{rel}:{line}: {name}" for line, name, _ in found]
    return bad


def test_no_time_read_outside_the_clock():
    bad = offenders()
    assert not bad, "time read outside the clock (use an injected clock, clock.wall_s or " \
                    "clock.unix_s, or mark '# wall: why'):\n" + "\n".join(bad)


def test_the_scan_sees_a_read(tmp_path):
    """The scan finds a read in code, not one in a string or a comment, and honours the
    marker."""
    p = tmp_path / "m.py"
    p.write_text('"""time.monotonic() in a docstring"""\nimport time\n'
                 "x = time.monotonic()  # a decision\n"
                 "y = time.perf_counter()  # wall: reported\n"
                 "# time.sleep(1)\n"
                 "z = f'{time.time_ns()}'\n")
    assert sorted(reads(p)) == [(3, "time.monotonic", False), (4, "time.perf_counter", True),
                                (6, "time.time_ns", False)]
