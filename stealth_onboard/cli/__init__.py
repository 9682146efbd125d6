"""The command line: all argument parsing is in this package. This module holds the top
parser, the logging set-up and the exit codes; each command's options and run are in its own
module (plan: evaluate and plan, compare, run, replay, layouts: layouts and calibrate,
campaign), the argument types they share in args.

Exit codes: 0 success, 2 bad input (a file, field or option at fault: the message names it),
1 the job ran but failed (for example a replay whose vehicle never reached the goal).
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import sys

from ..validation import FieldError

log = logging.getLogger("stealth_onboard")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="stealth-onboard",
        description="Real-time penetration path replanning for a stealth fixed-wing UAV.")
    p.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    from . import campaign, compare, layouts, plan, replay, run

    for register in (plan.register_evaluate, plan.register_plan, compare.register_compare,
                     run.register_run, replay.register_replay, layouts.register_layouts,
                     layouts.register_calibrate, campaign.register_campaign):
        register(sub)
    # the global options after the command too (``run ... -v``); counted apart, summed in main
    for command in sub.choices.values():
        command.add_argument("-v", "--verbose", action="count", default=0,
                             dest="verbose_after", help="more log output")
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    verbose = args.verbose + getattr(args, "verbose_after", 0)
    logging.basicConfig(
        level=logging.WARNING - 10 * min(verbose, 2),
        format="%(asctime)s %(levelname)s %(name)s %(message)s", stream=sys.stderr)
    try:
        if args.command in ("plan", "compare", "evaluate"):  # P_Net compiled before timings
            from ..physics import kernel

            kernel.warm_up()
        return int(args.func(args) or 0)
    except FieldError as exc:
        print(f"stealth-onboard: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # stdout closed early (``| head``): not an error of ours
        with contextlib.suppress(OSError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except OSError as exc:  # a file the job had to write (the options were checked first)
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"stealth-onboard: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
