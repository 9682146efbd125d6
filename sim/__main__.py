"""Command line of the sim: ``python -m sim vehicle ...`` and ``python -m sim threats ...``.

Argument parsing and logging set-up only; see ``docs/sim.md``.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import threading

from stealth_onboard.link.mission_server import ServerFlavour
from stealth_onboard.scenario import ScenarioError, load_scenario


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m sim", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)

    def common(sp: argparse.ArgumentParser) -> None:
        sp.add_argument("--scenario", required=True, help="scenario YAML file")
        sp.add_argument("--speedup", type=float, default=1.0,
                        help="sim seconds per wall second (default 1)")
        sp.add_argument("--t0-unix", type=float, default=None,
                        help="UNIX time of sim t = 0; give the same to every sim process")
        sp.add_argument("--duration", type=float, default=None,
                        help="stop after this many sim seconds (default: run until stopped)")
        sp.add_argument("--signing-key", default=None, metavar="FILE",
                        help="MAVLink 2 signing key file (32 bytes or 64 hex): sign every "
                             "link and accept only frames signed with it")
        sp.add_argument("-v", "--verbose", action="count", default=0)

    v = sub.add_parser("vehicle", help="the SITL fixed-wing speaking MAVLink")
    common(v)
    v.add_argument("--connect", action="append", required=True,
                   help="MAVLink URL (udpout:127.0.0.1:14550, udpin:..., tcp:...); repeat for "
                        "more links: telemetry goes to all of them")
    v.add_argument("--flavour", choices=[f.value for f in ServerFlavour], default="ardupilot")
    v.add_argument("--sysid", type=int, default=1)
    v.add_argument("--compid", type=int, default=1)
    v.add_argument("--initial-mission", choices=["none", "straight"], default="none",
                   help="pre-load the operator's mission: straight = start to goal")
    v.add_argument("--waypoints", type=int, default=4,
                   help="waypoints of the straight initial mission (default 4)")
    v.add_argument("--mission-file", default=None,
                   help="pre-load a QGC WPL 110 mission file (items as in the file)")
    v.add_argument("--lockstep", type=int, action="append", default=[], metavar="LINK",
                   help="lock-step: step the peer of the LINK-th --connect (0-based) and wait "
                   "for its LOCKSTEP_DONE at every step; repeat, in stepping order "
                   "(docs/sim.md, 'Lock-step replay')")
    v.add_argument("--lockstep-start", type=float, default=0.0, metavar="SIM_S",
                   help="lock-step: sim time of the first step (negative: frozen at the "
                   "start until t = 0)")
    v.add_argument("--lockstep-step", type=float, default=0.05, metavar="SIM_S",
                   help="lock-step: sim seconds per step (default 0.05)")
    v.add_argument("--mission-log", default=None, metavar="FILE",
                   help="append every accepted mission to FILE (JSON lines: sim time, items)")

    t = sub.add_parser("threats", help="send a scenario's threats as THREAT_REPORT")
    common(t)
    t.add_argument("--connect", required=True, help="MAVLink URL of the companion computer")
    t.add_argument("--vehicle", default=None,
                   help="MAVLink URL to hear the vehicle's GLOBAL_POSITION_INT on (range "
                        "triggers; and the clock when --t0-unix is not given)")
    t.add_argument("--sysid", type=int, default=200)
    t.add_argument("--compid", type=int, default=158)
    t.add_argument("--vehicle-sysid", type=int, default=1)
    t.add_argument("--t0-boot-s", type=float, default=0.0,
                   help="following the vehicle's clock: its time_boot (s) of sim t = 0; "
                        "known threats are sent every wall second before it")
    t.add_argument("--lockstep", action="store_true",
                   help="take the clock from the vehicle's LOCKSTEP_STEP on --vehicle and "
                   "answer each step once its reports are sent")
    t.add_argument("--position-noise-m", type=float, default=0.0, metavar="M",
                   help="sensor noise: each threat reported off its position by a fixed "
                   "offset, N(0, M) east and north, drawn per threat from --seed")
    t.add_argument("--seed", type=int, default=0, help="seed of the sensor noise")
    t.add_argument("--known-period", type=float, default=10.0,
                   help="restate every threat every this many sim seconds (default 10)")
    t.add_argument("--known-repeats", type=int, default=None,
                   help="restatements after the first report (default: unlimited)")
    r = sub.add_parser("relay", help="a lossy UDP relay on 127.0.0.1 (tests of bad links)")
    r.add_argument("--listen", type=int, required=True, help="port the vehicle sends to")
    r.add_argument("--to", type=int, required=True, help="port of the peer (daemon) to reach")
    r.add_argument("--loss", type=float, default=0.2,
                   help="share of datagrams dropped, and of those duplicated and reordered")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("-v", "--verbose", action="count", default=0)
    return p


def _exit_with_parent() -> None:
    """End this process (SIGTERM to itself, then a hard exit) once the process that started
    it is gone, as ArduPlane SITL does: a test runner killed before its clean-up must not
    leave a vehicle or an emitter running to skew every later timing."""
    parent = os.getppid()

    def watch() -> None:
        tick = threading.Event()
        while os.getppid() == parent:
            tick.wait(0.5)
        os.kill(os.getpid(), signal.SIGTERM)
        tick.wait(5.0)
        os._exit(3)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    _exit_with_parent()
    logging.basicConfig(level=logging.WARNING - 10 * min(args.verbose, 2),
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    if args.command == "relay":
        from sim.relay import run_relay

        return run_relay(args.listen, args.to, args.loss, args.seed)
    try:
        scenario = load_scenario(args.scenario)
    except (ScenarioError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    signing = None
    if args.signing_key:
        from stealth_onboard.link.errors import KeyFileError
        from stealth_onboard.link.signing import SigningConfig

        try:
            signing = SigningConfig.from_key_file(args.signing_key,
                                                  link_id=2 if args.command == "vehicle" else 3)
        except KeyFileError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    if args.command == "vehicle":
        from sim.autopilot import VehicleConfig, read_wpl_items, run_vehicle, straight_mission

        flavour = ServerFlavour(args.flavour)
        items: list = []
        try:
            if args.mission_file:
                items = read_wpl_items(args.mission_file)
            elif args.initial_mission == "straight":
                items = straight_mission(scenario, flavour, args.waypoints)
            config = VehicleConfig(scenario=scenario, connect=tuple(args.connect),
                                   speedup=args.speedup, flavour=flavour, system_id=args.sysid,
                                   component_id=args.compid, t0_unix=args.t0_unix,
                                   initial_mission=tuple(items), duration_s=args.duration,
                                   mission_log=args.mission_log, signing=signing,
                                   lockstep=tuple(args.lockstep),
                                   lockstep_start_s=args.lockstep_start,
                                   lockstep_step_s=args.lockstep_step)
        except (ValueError, OSError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        return run_vehicle(config)
    from sim.threats import EmitterConfig, run_emitter

    config = EmitterConfig(scenario=scenario, connect=args.connect, vehicle=args.vehicle,
                           speedup=args.speedup, t0_unix=args.t0_unix, system_id=args.sysid,
                           component_id=args.compid, vehicle_system_id=args.vehicle_sysid,
                           known_period_s=args.known_period, known_repeats=args.known_repeats,
                           duration_s=args.duration, signing=signing,
                           t0_boot_s=args.t0_boot_s, lockstep=args.lockstep,
                           position_noise_m=args.position_noise_m, seed=args.seed)
    try:
        return run_emitter(config)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
