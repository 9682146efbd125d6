"""Command line: argument parsing, logging set-up and exit codes -- nothing else.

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
from .args import (
    budget_ms,
    loss,
    nonneg,
    out_dir,
    out_path,
    positive,
    print_json,
    speedup,
)

log = logging.getLogger("stealth_onboard")


def _fmt_violations(violations) -> list[str]:
    return [f"  - {v['message']}" for v in violations] or ["  none"]


def print_evaluation_table(ev, out=sys.stdout, max_rows: int | None = None) -> None:
    d = ev.to_dict()
    sc = ev.scenario
    print(f"scenario {sc.name}: {len(sc.threats)} radars, RCS {d['rcs']['model']}, "
          f"s = {sc.scans} scans, K0 rule {d['fusion']['k0']}", file=out)
    print(f"{'#':>4} {'x_km':>8} {'y_km':>8} {'z_km':>6} {'t_s':>8} {'hdg':>7} {'pitch':>6} "
          f"{'roll':>6} {'M':>3} {'K0':>3} {'P_net':>7}", file=out)
    rows = d["points"]
    shown = rows if max_rows is None or len(rows) <= max_rows else rows[:max_rows]
    for i, p in enumerate(shown):
        m = sum(r["active"] for r in p["radars"])
        print(f"{i:>4} {p['x_km']:>8.3f} {p['y_km']:>8.3f} {p['z_km']:>6.3f} {p['t_s']:>8.1f} "
              f"{p['heading_deg']:>7.1f} {p['pitch_deg']:>6.1f} {p['roll_deg']:>6.1f} "
              f"{m:>3} {p['k0']:>3} {p['p_net']:>7.4f}", file=out)
    if len(shown) < len(rows):
        print(f"  ... {len(rows) - len(shown)} more points (use --json for all)", file=out)
    s = d["summary"]
    print(f"distance {s['distance_km']:.3f} km, P_h {s['p_h']:.4f} (peak P_net), "
          f"mean P_net {s['mean_p_net']:.4f}, {s['time_above_0_4_s']:.1f} s above 0.4", file=out)
    print("violations:", file=out)
    for line in _fmt_violations(s["violations"]):
        print(line, file=out)


def cmd_evaluate(args) -> int:
    from ..analysis.evaluate import evaluate_points, read_route_csv
    from ..scenario import load_scenario

    scenario = load_scenario(args.scenario)
    xyz, heading, roll = read_route_csv(args.route)
    ev = evaluate_points(scenario, xyz, heading, roll, all_threats=args.all_threats)
    if args.json:
        print_json(ev.to_dict())
    else:
        print_evaluation_table(ev)
    return 0


def cmd_plan(args) -> int:
    from ..analysis.evaluate import write_route_csv
    from ..analysis.planned_route import plan_scenario
    from ..scenario import load_scenario

    scenario = load_scenario(args.scenario)
    out_path(args.out, "--out")
    out_path(args.export, "--export")
    if args.export:
        from ..mission.export import UnknownMissionFormat, mission_format

        try:  # a bad file name fails before any planning
            mission_format(args.export)
        except UnknownMissionFormat as exc:
            print(f"stealth-onboard: error: --export: {exc}", file=sys.stderr)
            return 2
    planner, termination = _plan_planner(args)
    planned = plan_scenario(scenario, args.algorithm, all_threats=args.all_threats,
                            planner=planner, termination=termination)
    result, ev = planned.result, planned.evaluation
    if args.out:
        write_route_csv(args.out, ev.xyz_km, ev.course_rad, ev.roll_rad)
    exported = None
    if args.export:
        from ..mission.export import export_mission

        threats = scenario.threats if args.all_threats else None
        exported = export_mission(args.export, result.waypoints_km, scenario, threats=threats)
    if args.json:
        print_json(planned.to_dict())
    else:
        print(f"{planned.algorithm}: {result.status.value} in {planned.runtime_s * 1000:.1f} "
              f"ms, {len(result.waypoints_km)} waypoints, cost {result.cost:.2f}")
        print(_refined_line(planned, args))
        for i, p in enumerate(result.waypoints_km):
            print(f"  wp {i:>2}: ({p[0]:7.3f}, {p[1]:7.3f}, {p[2]:6.3f}) km")
        print_evaluation_table(ev, max_rows=0)
        if args.out:
            print(f"track written to {args.out} ({len(ev.t_s)} points every <= 0.1 km)")
        if exported is not None:
            print(f"mission written to {args.export}")
    return 0 if result.complete else 1


def _plan_planner(args):
    """The planner and termination of ``plan``: the named search wrapped in route refinement
    as the daemon builds it (config.refined_planner, the default ``planner.refine``) unless
    --no-refine; with --budget-ms the daemon worker's deadline, ``cycle.deadline_fraction``
    of the budget (the search gets ``plan_share`` of it, the refinement the rest)."""
    from ..daemon.config import CycleConfig, refined_planner
    from ..planning.registry import make_planner
    from ..planning.termination import Deadline

    planner = make_planner(args.algorithm)
    if not args.no_refine:
        planner = refined_planner(planner)
    termination = None
    if args.budget_ms is not None:
        termination = Deadline(CycleConfig().deadline_fraction * args.budget_ms / 1000.0)
    return planner, termination


def _refined_line(planned, args) -> str:
    """``refined: yes (search X ms, refinement Y ms ...)`` or why not."""
    info = planned.refinement
    if args.no_refine:
        return "refined: no (--no-refine: the search's route)"
    if info is None:
        return (f"refined: no (the search ended {planned.result.status.value}: no complete "
                "route to refine)")
    what = ("the search's route kept: refinement found none better" if info["kept_input"]
            else f"peak P_net {info['peak_before']:.3f} -> {info['peak_after']:.3f}, cost "
            f"{info['cost_before']:.2f} -> {info['cost_after']:.2f}")
    return (f"refined: yes (search {info['search_s'] * 1000:.0f} ms, refinement "
            f"{info['elapsed_s'] * 1000:.0f} ms; {what})")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="stealth-onboard",
        description="Real-time penetration path replanning for a stealth fixed-wing UAV.")
    p.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    e = sub.add_parser("evaluate", help="detection figures of a route CSV (eq. 1-12)",
                       description="Evaluate each row of a route CSV (x_km,y_km,z_km and "
                       "optionally heading_deg,roll_deg) against a scenario's radar net.")
    e.add_argument("scenario", help="scenario YAML file")
    e.add_argument("route", help="route CSV: x_km,y_km,z_km[,heading_deg,roll_deg]")
    e.add_argument("--all-threats", action="store_true",
                   help="every pop-up active from the start (default: from its trigger on)")
    e.add_argument("--json", action="store_true", help="one JSON object on stdout")
    e.set_defaults(func=cmd_evaluate)

    from ..planning.registry import ALGORITHMS, DEFAULT_ALGORITHM

    pl = sub.add_parser("plan", help="plan a route through a scenario and evaluate it",
                        description="Plan from the scenario's start to its goal against the "
                        "threats known at the start, then evaluate the flown track (sampled "
                        "every 0.1 km) as evaluate does.")
    pl.add_argument("scenario", help="scenario YAML file")
    pl.add_argument("--algorithm", choices=ALGORITHMS, default=DEFAULT_ALGORITHM)
    pl.add_argument("--all-threats", action="store_true",
                    help="plan and evaluate as if every pop-up were known from the start")
    pl.add_argument("--out", metavar="ROUTE.csv",
                    help="write the evaluated track (x,y,z,heading,roll every <= 0.1 km)")
    pl.add_argument("--export", metavar="FILE",
                    help="write the mission for a ground station: .plan (QGroundControl) or "
                    ".waypoints (QGC WPL 110)")
    pl.add_argument("--no-refine", action="store_true",
                    help="the bare search's route (default: refined as the daemon refines "
                    "every route, docs/planners.md 'Route refinement')")
    pl.add_argument("--budget-ms", type=budget_ms, metavar="MS",
                    help="plan within one daemon cycle's budget (the search and refinement "
                    "stop at cycle.deadline_fraction of MS, as in the daemon); default: no "
                    "limit, the search to its end, then refinement until it converges")
    pl.add_argument("--json", action="store_true", help="one JSON object on stdout")
    pl.set_defaults(func=cmd_plan)

    for register in _EXTRA_COMMANDS:
        register(sub)
    # the global options after the command too (``run ... -v``); counted apart, summed in main
    for command in sub.choices.values():
        command.add_argument("-v", "--verbose", action="count", default=0,
                             dest="verbose_after", help="more log output")
    return p


def cmd_replay(args) -> int:
    from pathlib import Path

    from sim.replay import ReplayOptions, replay

    out_path(args.tlog, "--tlog")
    out_dir(args.plots, "--plots")
    if args.signing_key:
        from ..link.errors import KeyFileError
        from ..link.signing import load_key_file

        try:
            load_key_file(args.signing_key)
        except KeyFileError as exc:
            raise FieldError("(command line)", "--signing-key", "a signing key file (32 raw "
                             "bytes or 64 hex characters)", args.signing_key,
                             detail=str(exc)) from exc
    opts = ReplayOptions(speedup=args.speedup, flavour=args.flavour,
                         tlog=Path(args.tlog).resolve() if args.tlog else None,
                         signing_key=Path(args.signing_key).resolve() if args.signing_key
                         else None, loss=args.loss,
                         workdir=Path(args.workdir).resolve() if args.workdir else None,
                         autopilot=args.autopilot, ardupilot_bin=args.ardupilot_bin,
                         airframe=args.airframe,
                         clock="realtime" if args.realtime else "lockstep", seed=args.seed,
                         noise_m=args.noise_m, budget_work=args.budget_work,
                         **({"work_units_per_ms": args.work_units_per_ms}
                            if args.work_units_per_ms else {}))
    if args.autopilot == "ardupilot" and (args.loss or args.signing_key):
        raise FieldError("(command line)", "--autopilot ardupilot",
                         "no --loss or --signing-key (built-in vehicle only)", "given")
    from sim.ardupilot import ArduPilotError

    try:
        report = replay(args.scenario, opts, progress=lambda m: print(m, file=sys.stderr,
                                                                      flush=True))
    except ArduPilotError as exc:
        print(f"stealth-onboard: error: {exc}", file=sys.stderr)
        return 2 if "binary" in str(exc) else 1
    if args.plots:
        from ..analysis.plots import write_replay_plots

        write_replay_plots(report, args.scenario, args.plots)
    if args.json:
        print_json(report.to_dict())
    else:
        d = report.to_dict()
        w = d["wall"]
        pace = "lock-step" if d["clock"] == "lockstep" else f"x{w['speedup']:g}"
        print(f"replay {d['scenario']} ({d['flavour']}, {pace}, seed {d['seed']}): goal "
              f"{'reached' if d['reached_goal'] else 'NOT reached'} after "
              f"{d['flight_time_s']:.0f} s, {d['flown_distance_km']:.2f} km flown, "
              f"P_h {d['p_h']:.3f}")
        c = w["cycle_ms"]
        def fmt(v):
            return ("-" if v is None else f"{v:.1f}")
        print(f"  replans {d['replans']}, uploads {d['uploads_ok']} ok / "
              f"{d['uploads_failed']} failed; planning ms p50 {fmt(c['p50'])} p99 "
              f"{fmt(c['p99'])} max {fmt(c['max'])} (budget {d['budget_ms']:.0f}), "
              f"{w['over_budget_cycles']} over budget; {w['elapsed_s']:.0f} s of wall time")
        for pop in d["popups"]:
            why = ", ".join(pop["upload_reasons"]) or "no upload"
            print(f"  pop-up {pop['id']}: on at {pop['trigger_s']} s, "
                  f"{pop['uploads_after']} upload(s) after it; until the next pop-up: {why}")
        print(f"  violations: {len(d['violations'])}")
        for v in d["violations"][:10]:
            print(f"    - {v['message']}")
    return 0 if report.reached_goal and report.daemon_exit_code == 0 else 1


def _register_replay(sub) -> None:
    r = sub.add_parser("replay", help="SITL replay: fly a scenario with the daemon replanning",
                       description="Start the SITL vehicle (holding a straight mission from "
                       "start to goal), the threat emitter and the daemon as separate "
                       "processes on 127.0.0.1, fly the scenario to its end and report.")
    r.add_argument("scenario", help="scenario YAML file")
    r.add_argument("--speedup", type=speedup, default=None,
                   help="simulated seconds per wall second (default 4; with ArduPlane 20 for "
                   "the trainer, 5 for the jet; the daemon runs its "
                   "1 Hz cycles in wall time, so a higher speed-up makes it react later in "
                   "flight distance)")
    r.add_argument("--realtime", action="store_true",
                   help="every process on wall time x --speedup (the default is lock-step: "
                   "one simulation clock, the daemon's planning charged to it, as fast as "
                   "the machine allows, the same report on any machine; docs/sim.md)")
    r.add_argument("--seed", type=int, default=0,
                   help="seed of every random choice (sensor noise, the lossy relay)")
    r.add_argument("--noise-m", type=nonneg, default=0.0, metavar="M",
                   help="sensor noise: each threat reported off its position by N(0, M) m "
                   "east and north, fixed per threat (seeded)")
    r.add_argument("--budget-work", type=positive, default=None, metavar="UNITS",
                   help="lock-step: the planner's work budget per cycle (default 0.7 x "
                   "budget x --work-units-per-ms)")
    r.add_argument("--work-units-per-ms", type=positive, default=None, metavar="RATE",
                   help="lock-step: the stated machine's rate (stealth-onboard calibrate; "
                   "default sim.replay.REFERENCE_WORK_UNITS_PER_MS)")
    r.add_argument("--flavour", choices=("ardupilot", "px4"), default="ardupilot")
    r.add_argument("--json", action="store_true", help="one JSON object on stdout")
    r.add_argument("--tlog", metavar="FILE", help="the daemon's telemetry log")
    r.add_argument("--plots", metavar="DIR", help="write PNG figures of the flight")
    r.add_argument("--loss", type=loss, default=0.0,
                   help="relay the vehicle-daemon link dropping, duplicating and reordering "
                   "this share of packets")
    r.add_argument("--signing-key", metavar="FILE", help="sign every link with this key")
    r.add_argument("--workdir", metavar="DIR", help="keep the processes' logs here")
    r.add_argument("--autopilot", choices=("sim", "ardupilot"), default="sim",
                   help="the vehicle: the built-in sim (default) or ArduPlane SITL "
                   "(docs/sim.md, 'ArduPlane in the loop')")
    r.add_argument("--ardupilot-bin", metavar="PATH",
                   help="the ArduPlane SITL binary (default $STEALTH_ONBOARD_ARDUPILOT_BIN, "
                   "else ../shared/ardupilot/arduplane beside the repository)")
    r.add_argument("--airframe", choices=("plane", "plane-jet"), default=None,
                   help="ArduPlane model (default: the one nearest the scenario's speed)")
    r.set_defaults(func=cmd_replay)


def _register_run(sub) -> None:
    from .run import register_run

    register_run(sub)


def _register_compare(sub) -> None:
    from .compare import register_compare

    register_compare(sub)


def cmd_layouts(args) -> int:
    from ..layouts import LayoutError, generate, write_layouts

    try:
        scenarios = generate(args.family, args.count, args.seed)
    except LayoutError as exc:
        print(f"stealth-onboard: error: {exc}", file=sys.stderr)
        return 2
    try:
        paths = write_layouts(args.out, scenarios,
                              header=f"stealth-onboard layouts --family {args.family} "
                              f"--count {args.count} --seed {args.seed}")
    except OSError as exc:
        print(f"stealth-onboard: error: --out {args.out}: {exc.strerror or exc}",
              file=sys.stderr)
        return 2
    print(f"{len(paths)} {args.family} layouts (seed {args.seed}) written to {args.out}")
    return 0


def _register_layouts(sub) -> None:
    from ..layouts import FAMILIES

    r = sub.add_parser("layouts", help="write random threat layouts as scenario files",
                       description="Generate scenario files of one layout family "
                       "(docs/scenarios.md, 'Generated layouts'); the same seed gives the "
                       "same files.")
    r.add_argument("--family", required=True, choices=FAMILIES)
    r.add_argument("--count", type=int, default=10, help="number of layouts (default 10)")
    r.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    r.add_argument("--out", required=True, metavar="DIR", help="directory for the YAML files")
    r.set_defaults(func=cmd_layouts)


def cmd_calibrate(args) -> int:
    import json

    from ..calibrate import calibrate
    from ..layouts import LayoutError

    try:
        cal = calibrate(args.family, args.layouts, args.seed, args.budget_ms)
    except LayoutError as exc:
        print(f"stealth-onboard: error: {exc}", file=sys.stderr)
        return 2
    d = cal.to_dict()
    if args.json:
        print(json.dumps(d))
        return 0
    print(f"work units per ms of planning on this machine: {d['work_units_per_ms']:.0f} "
          f"(median of {d['calls']} planning calls on {d['layouts']} {d['family']} layouts, "
          f"seed {d['seed']}, {d['budget_ms']:g} ms each)")
    print(f"  spread: p10 {d['p10']:.0f}, p90 {d['p90']:.0f} ({d['spread_pct']:.0f} % of the "
          f"median), min {d['min']:.0f}, max {d['max']:.0f}")
    print(f"  a budget of B ms on this machine: cycle.budget_work: B x "
          f"{d['work_units_per_ms']:.0f}, cycle.work_units_per_ms: "
          f"{d['work_units_per_ms']:.0f}")
    return 0


def _register_calibrate(sub) -> None:
    from ..layouts import FAMILIES

    r = sub.add_parser("calibrate", help="planning work units per millisecond on this machine",
                       description="Plan generated layouts with the daemon's default planner "
                       "and print how many work units (P_Net point-radar pairs, what "
                       "cycle.budget_work counts) this machine does per ms of planning: the "
                       "median and spread over the planning calls (docs/configuration.md).")
    r.add_argument("--family", choices=FAMILIES, default="paper")
    r.add_argument("--layouts", type=int, default=4, help="layouts planned (default 4)")
    r.add_argument("--seed", type=int, default=1, help="layouts' seed (default 1)")
    r.add_argument("--budget-ms", type=float, default=140.0,
                   help="deadline of each planning call (default 140: the daemon's 0.7 x 200)")
    r.add_argument("--json", action="store_true", help="one JSON object on stdout")
    r.set_defaults(func=cmd_calibrate)


def _register_campaign(sub) -> None:
    from .campaign import register_campaign

    register_campaign(sub)


_EXTRA_COMMANDS: list = [_register_compare, _register_run, _register_replay, _register_layouts,
                         _register_calibrate, _register_campaign]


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
