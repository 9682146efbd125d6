"""``stealth-onboard compare``: its options and run; the comparison itself is
:mod:`stealth_onboard.analysis.compare` (docs/compare.md)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from ..planning.registry import ALGORITHMS
from .args import out_dir


def _algorithm_list(text: str) -> list[str]:
    names = [a.strip() for a in text.split(",") if a.strip()]
    if not names:
        raise argparse.ArgumentTypeError("expected a comma-separated list of algorithms")
    for a in names:
        if a not in ALGORITHMS:
            raise argparse.ArgumentTypeError(
                f"unknown algorithm {a!r}: expected some of {', '.join(ALGORITHMS)}")
    return names


def _seconds(text: str, zero_ok: bool) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not (math.isfinite(v) and (v >= 0 if zero_ok else v > 0)):
        what = "a number of seconds >= 0" if zero_ok else "a positive number of seconds"
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return v


def _positive_seconds(text: str) -> float:
    return _seconds(text, zero_ok=False)


def _seconds_or_zero(text: str) -> float:
    return _seconds(text, zero_ok=True)


def cmd_compare(args) -> int:
    from ..analysis.compare import compare, print_table, progress_line, rows_to_json
    from ..planning.termination import Deadline, Never
    from ..scenario import load_scenario

    scenarios = [load_scenario(p) for p in args.scenario]  # FieldError -> exit 2 in the CLI
    out_dir(args.plots, "--plots")
    termination = Never if args.deadline is None else (lambda: Deadline(args.deadline))

    def progress(row, done, total):
        print(progress_line(row, done, total), file=sys.stderr, flush=True)

    try:
        rows = compare(scenarios, args.algorithms, progress=progress, termination=termination,
                       reaction_s=args.reaction_s, refine=args.refine)
    except ImportError as exc:
        print(f"stealth-onboard: error: a planner is not available: {exc}", file=sys.stderr)
        return 1
    if args.json:
        json.dump(rows_to_json(rows), sys.stdout, separators=(",", ":"), allow_nan=False)
        sys.stdout.write("\n")
    else:
        print_table(rows, {s.name: s for s in scenarios})
    if args.plots:
        from ..analysis.plots import write_plots

        for path in write_plots(rows, scenarios, args.plots):
            print(f"wrote {path}", file=sys.stderr)
    return 0


def register_compare(subparsers) -> argparse.ArgumentParser:
    """Add ``compare SCENARIO... [--json] [--plots DIR] [--algorithms a,b]`` to a CLI."""
    c = subparsers.add_parser(
        "compare", help="the paper's Tables 5, 7, 9: every algorithm, original and replanning",
        description="Plan and fly each scenario with each algorithm in the paper's two "
        "situations (original plan on the known threats; replanning at each pop-up) and "
        "report flown distance, P_h (peak P_Net along the flown track, threats active from "
        "their triggers), planning time, goal reached and limit violations, with the paper's "
        "figures beside ours.")
    c.add_argument("scenario", nargs="+", help="scenario YAML file(s)")
    c.add_argument("--json", action="store_true",
                   help='one JSON object {"rows": [...]} on stdout')
    c.add_argument("--plots", metavar="DIR", type=Path,
                   help="write PNG figures like the paper's Fig. 10-18 into DIR")
    c.add_argument("--algorithms", type=_algorithm_list, default=list(ALGORITHMS),
                   metavar="A,B", help=f"comma-separated subset of {', '.join(ALGORITHMS)} "
                   "(default: all)")
    c.add_argument("--deadline", type=_positive_seconds, default=None, metavar="SECONDS",
                   help="stop each planner call after this long (default: run to completion; "
                   "a stopped call's best-so-far route is flown and reported)")
    c.add_argument("--reaction-s", type=_seconds_or_zero, default=0.0, metavar="SECONDS",
                   help="in the replanning situation, the vehicle flies on along its old route "
                   "with the pop-up on for this long before the new route takes over: the "
                   "time a real system needs to hear of it, plan and upload (default 0, as in "
                   "the paper)")
    c.add_argument("--refine", action="store_true",
                   help="refine every planner's complete routes (planning/refine.py, as the "
                   "daemon does by default); rows are named ALGORITHM+refine")
    c.set_defaults(func=cmd_compare)
    return c
