"""``stealth-onboard replay``: its options, the SITL replay it starts and the report it
prints (the replay itself is sim/replay.py)."""

from __future__ import annotations

import sys
from pathlib import Path

from ..validation import FieldError
from .args import loss, nonneg, out_dir, out_path, positive, print_json, speedup


def cmd_replay(args) -> int:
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
                         planner=args.planner,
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
        print(f"replay {d['scenario']} ({d['planner']}, {d['flavour']}, {pace}, seed "
              f"{d['seed']}): goal "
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


def register_replay(sub) -> None:
    from ..planning.registry import ALGORITHMS, DEFAULT_ALGORITHM

    r = sub.add_parser("replay", help="SITL replay: fly a scenario with the daemon replanning",
                       description="Start the SITL vehicle (holding a straight mission from "
                       "start to goal), the threat emitter and the daemon as separate "
                       "processes on 127.0.0.1, fly the scenario to its end and report.")
    r.add_argument("scenario", help="scenario YAML file")
    r.add_argument("--speedup", type=speedup, default=None,
                   help="simulated seconds per wall second (default 4; with ArduPlane 20 for "
                   "the trainer, 2 for the jet; the daemon runs its "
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
    r.add_argument("--planner", choices=ALGORITHMS, default=DEFAULT_ALGORITHM,
                   help="the daemon's planner (its planner.name; default %(default)s)")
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
