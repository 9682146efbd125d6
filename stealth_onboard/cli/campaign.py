"""``stealth-onboard campaign``: argument parsing and the run; the work is in the
stealth_onboard.campaign package (docs/campaigns.md)."""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
from pathlib import Path

from ..campaign.tasks import (
    DEFAULT_BUDGETS,
    DEFAULT_DEADLINE_S,
    DEFAULT_DEADLINES,
    SITUATIONS,
    TaskError,
)
from ..planning.registry import ALGORITHMS, REFERENCE
from .args import number


def _names(text: str, allowed, what: str) -> list[str]:
    names = [a.strip() for a in text.split(",") if a.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list of {what}")
    for a in names:
        if a not in allowed:
            raise argparse.ArgumentTypeError(
                f"unknown {what[:-1]} {a!r}: expected some of {', '.join(allowed)}")
    return names


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


def _budgets(text: str) -> dict[str, int]:
    """``N`` (every algorithm) or ``A=N,B=M`` (those algorithms; the rest keep defaults)."""
    names = (*ALGORITHMS, REFERENCE)
    if "=" not in text:
        n = _positive_int(text)
        return dict.fromkeys(names, n)
    out = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        a, _, n = part.partition("=")
        if a.strip() not in names:
            raise argparse.ArgumentTypeError(
                f"unknown algorithm {a.strip()!r} in --budget: expected some of "
                f"{', '.join(names)}")
        out[a.strip()] = _positive_int(n.strip())
    return out


def _seconds(text: str) -> float:
    return number(text, "a positive number of seconds", lambda v: v > 0)


def _address(text: str) -> str:
    host, sep, port = text.rpartition(":")
    if text != "auto" and not (sep and host and port.isdigit()):
        raise argparse.ArgumentTypeError(f"expected HOST:PORT of a Ray head (or auto), got "
                                         f"{text!r}")
    return text


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def cmd_campaign(args) -> int:
    from ..campaign.store import ResultStore, StoreError
    from .args import out_dir

    workers = args.workers
    if args.replay:
        clash = [o for o, v in (("--situations", args.situations), ("--budget", args.budget),
                                ("--reference", args.reference)) if v]
        if clash:
            print(f"stealth-onboard: error: --replay: {', '.join(clash)} apply to compare's "
                  "flights only (a replay's situation is the replay, its budget the replay's "
                  "work budget: --budget-work)", file=sys.stderr)
            return 2
        if workers is None and args.address is None:  # a replay is 3 processes itself
            workers = max(1, (os.cpu_count() or 1) // 2)
    elif args.budget_work is not None:
        print("stealth-onboard: error: --budget-work is a replay's work budget per cycle: it "
              "needs --replay (compare's flights take --budget)", file=sys.stderr)
        return 2
    try:
        store = ResultStore(args.out)
        out_dir(args.report, "--report")
        from ..campaign.tasks import REPLAY_ALGORITHMS, make_replay_tasks, make_tasks

        if args.replay:
            tasks = make_replay_tasks(args.layouts, args.algorithms or REPLAY_ALGORITHMS,
                                      args.seeds, args.deadline, args.budget_work)
        else:
            tasks = make_tasks(args.layouts, args.algorithms or ALGORITHMS,
                               args.situations or SITUATIONS, args.seeds, args.budget,
                               args.deadline, args.reference)
    except (TaskError, StoreError) as exc:
        print(f"stealth-onboard: error: {exc}", file=sys.stderr)
        return 2
    try:
        store.lock()
    except StoreError as exc:
        print(f"stealth-onboard: error: --out {exc}", file=sys.stderr)
        return 2
    # SIGTERM as Ctrl-C: the rows done so far are flushed and Ray is stopped on the way out
    old_term = signal.signal(signal.SIGTERM, _interrupt)
    try:
        from ..campaign.runner import run_tasks

        made: dict[str, str] = {}  # task key -> the code version of the row this run made
        prog = run_tasks(tasks, store, workers=workers, address=args.address,
                         any_version=args.resume_any_version,
                         on_row=lambda r: made.__setitem__(r["task_key"], r.get("code_version")))
        store.compact()
    finally:
        signal.signal(signal.SIGTERM, old_term)
        store.unlock()
    from ..campaign.store import pick_rows
    from ..campaign.tasks import task_version

    # the rows this run made (a worker's code may have changed since this process started),
    # else the stored rows of this code version
    rows = pick_rows(store.read().to_pylist(),
                     {t.key: made.get(t.key, task_version(t)) for t in tasks},
                     args.resume_any_version)
    print(f"{len(rows)} of {len(tasks)} task results in {args.out} ({prog.skipped} from "
          f"before, {prog.done} now; {prog.failed} errors, {prog.deadline} past the deadline)",
          file=sys.stderr)
    from ..campaign.summary import format_summary, summarize

    s = summarize(rows, total=len(tasks))
    if args.json:
        json.dump(s, sys.stdout, separators=(",", ":"))
        sys.stdout.write("\n")
    else:
        print(format_summary(s))
    if args.report:
        from ..campaign.report import write_report

        for p in write_report(rows, args.report):
            print(f"wrote {p}", file=sys.stderr)
    return 0


def register_campaign(subparsers) -> argparse.ArgumentParser:
    budgets = ", ".join(f"{a} {n}" for a, n in DEFAULT_BUDGETS.items()) + (
        ", reference: its lattice's size on the layout")
    c = subparsers.add_parser(
        "campaign", help="every planner on many layouts, locally or on a Ray cluster",
        description="Fly every (layout, algorithm, situation, seed) as compare does, on a "
        "local Ray instance or a Ray cluster, and keep the rows in a Parquet results folder "
        "(resumable); print a summary per algorithm x situation x family. Each planner call "
        "is bounded by a work budget (counted expansions), so results are the same on every "
        "machine; docs/campaigns.md.")
    c.add_argument("layouts", nargs="+", metavar="LAYOUT_OR_DIR",
                   help="scenario files, or folders of them (*.yaml)")
    c.add_argument("--algorithms", type=lambda t: _names(t, ALGORITHMS, "algorithms"),
                   default=None, metavar="A,B",
                   help=f"comma-separated subset of {', '.join(ALGORITHMS)} (default: all; "
                   "--replay: the planner each replay's daemon runs)")
    c.add_argument("--situations", type=lambda t: _names(t, SITUATIONS, "situations"),
                   default=None, metavar="S,T",
                   help="original and/or replanning (default: both; not with --replay)")
    c.add_argument("--seeds", type=_positive_int, default=1, metavar="K",
                   help="seeds 0..K-1 per task: seed 0 flies the layout as written, seed k >= "
                   "1 a variant (start course and pop-up times drawn from k; default 1); --replay: "
                   "the replay's --seed k, the layout as written")
    c.add_argument("--budget", type=_budgets, default=None, metavar="N|A=N,...",
                   help=f"counted expansions per planner call: what decides the results "
                   f"(default {budgets})")
    c.add_argument("--budget-work", type=_positive_int, default=None, metavar="UNITS",
                   help="--replay: the replay's work budget per planning cycle, P_Net "
                   "point-radar pairs (default: the replay's, 0.7 x 200 ms x 2500 units/ms; "
                   "docs/sim.md)")
    c.add_argument("--deadline", type=_seconds, default=None, metavar="S",
                   help="wall-clock stall guard per planner call; a flight past it is kept "
                   f"with status deadline (default {DEFAULT_DEADLINE_S:g} s, the reference "
                   f"{DEFAULT_DEADLINES[REFERENCE]:g} s)")
    where = c.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_positive_int, default=None, metavar="N",
                       help="a local Ray instance of N workers (default: all cores; "
                       "--replay: half of them, at least 1)")
    where.add_argument("--address", type=_address, default=None, metavar="HOST:PORT",
                       help="run on the Ray cluster whose head is at HOST:PORT")
    c.add_argument("--out", required=True, type=Path, metavar="RESULTS.parquet",
                   help="results folder (a Parquet dataset); tasks with a row of the same "
                   "code version in it are skipped")
    c.add_argument("--resume-any-version", action="store_true",
                   help="also skip (and summarise) tasks whose row in --out was made by "
                   "another code version")
    c.add_argument("--report", type=Path, metavar="DIR", help="write PNG figures into DIR")
    c.add_argument("--reference", action="store_true",
                   help="also fly the reference search per layout and report each planner's "
                   "gap to it and the layouts flown through the net")
    c.add_argument("--replay", action="store_true",
                   help="one lock-step SITL replay per (layout, seed) instead of compare's "
                   "flights, as 'stealth-onboard replay LAYOUT --seed S' runs it (situation "
                   "replay; docs/campaigns.md)")
    c.add_argument("--json", action="store_true", help="the summary as one JSON object")
    c.set_defaults(func=cmd_campaign)
    return c
