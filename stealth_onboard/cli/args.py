"""Argument types and path checks shared by the commands: each raises the error argparse
reports for an option (exit code 2), or a FieldError naming the option, before any work."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

from ..validation import FieldError


def print_json(obj) -> None:
    json.dump(obj, sys.stdout, indent=None, separators=(",", ":"), allow_nan=False)
    sys.stdout.write("\n")


def number(text: str, what: str, ok) -> float:
    """``text`` as a finite number that ``ok`` accepts, else an argparse error saying
    ``what`` was expected (argparse names the option and exits with code 2)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and ok(value)):
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return value


def budget_ms(text: str) -> float:
    return number(text, "milliseconds > 0", lambda v: v > 0)


def speedup(text: str) -> float:
    return number(text, "a speed-up > 0 (simulated seconds per wall second)", lambda v: v > 0)


def loss(text: str) -> float:
    return number(text, "a share of packets in [0, 1)", lambda v: 0 <= v < 1)


def positive(text: str) -> float:
    return number(text, "a positive number", lambda v: v > 0)


def nonneg(text: str) -> float:
    return number(text, "a number >= 0", lambda v: v >= 0)


def out_path(path: str | None, option: str) -> None:
    """A file to write: its folder must exist (checked before any work is done)."""
    if path is None:
        return
    if Path(path).is_dir():
        raise FieldError("(command line)", option, "a file path (this is a folder)", path)
    if not Path(path).resolve().parent.is_dir():
        raise FieldError("(command line)", option, "a file in an existing folder", path)


def out_dir(path, option: str) -> None:
    """A folder to write into, made if missing (``--plots``): checked before any work is
    done. What exists of it must be a writable folder."""
    if path is None:
        return
    p = Path(path).resolve()
    while not p.exists():
        p = p.parent
    if not p.is_dir():
        raise FieldError("(command line)", option, "a folder (or one that can be made)",
                         str(path), detail=f"{p} is a file")
    if not os.access(p, os.W_OK | os.X_OK):
        raise FieldError("(command line)", option, "a folder we may write in", str(path),
                         detail=f"{p} is not writable")
