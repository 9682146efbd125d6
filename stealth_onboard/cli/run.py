"""``stealth-onboard run``: its options, the configuration they give (a file, or the
defaults, with --connect and --tlog applied), --goal, and the daemon started with them."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from ..physics.region import Region
from ..validation import FieldError
from .args import out_path

if TYPE_CHECKING:
    from ..daemon.config import DaemonConfig

DEFAULT_REGION = Region((-50.0, 50.0), (-50.0, 50.0), (0.0, 3.0))
"""Without a configuration file: 100 x 100 km around the origin (the vehicle's home), 0-3 km up."""


def default_config(url: str) -> DaemonConfig:
    """The configuration used without ``--config``: the paper's vehicle (500 km/h, 60/60/45
    deg), its ellipsoid RCS, s = 3, rank-K fusion, 1 Hz cycles with 200 ms budgets, the
    :data:`DEFAULT_REGION`, the origin from the vehicle's home, the goal from its mission."""
    from ..daemon.config import DaemonConfig, DetectionConfig, LinkConfig
    from ..physics.limits import VehicleLimits
    from ..physics.rcs import EllipsoidRcs

    return DaemonConfig(source="(defaults)", link=LinkConfig(url=url), limits=VehicleLimits(),
                        region=DEFAULT_REGION,
                        detection=DetectionConfig(EllipsoidRcs(0.3172, 0.1784, 1.003)))


def config_for_run(config_path: str | None, url: str | None, tlog: str | None = None
                   ) -> DaemonConfig:
    """The configuration file (or the defaults), with ``--connect`` and ``--tlog`` applied.
    ``--connect`` is checked as ``link.url`` is; errors name the option."""
    from ..daemon.config import check_url, load_config

    if url is not None:
        check_url(url, "(command line)", "--connect")
    if config_path is None:
        if url is None:
            raise FieldError("(command line)", "--connect", "a MAVLink URL (or --config)")
        cfg = default_config(url)
    else:
        cfg = load_config(config_path)
        if url is not None:
            cfg = replace(cfg, link=replace(cfg.link, url=url))
    if tlog is not None:
        cfg = replace(cfg, logs=replace(cfg.logs, tlog=Path(tlog)))
    if cfg.logs.tlog is not None and not Path(cfg.logs.tlog).parent.is_dir():
        source, name = ("(command line)", "--tlog") if tlog is not None else (cfg.source,
                                                                             "logs.tlog")
        raise FieldError(source, name, "a path in an existing folder", str(cfg.logs.tlog))
    return cfg


def parse_goal(text: str) -> tuple[float, float, float]:
    """``LAT,LON,ALT`` (degrees, degrees, metres AMSL) -> a tuple; errors name --goal."""
    parts = text.split(",")
    try:
        lat, lon, alt = (float(p) for p in parts)
    except ValueError:
        raise FieldError("(command line)", "--goal", "LAT,LON,ALT (deg, deg, m AMSL)",
                         text) from None
    if not (all(math.isfinite(v) for v in (lat, lon, alt)) and -90 <= lat <= 90
            and -180 <= lon <= 180):
        raise FieldError("(command line)", "--goal", "a latitude in [-90, 90] and a longitude "
                         "in [-180, 180]", text)
    return lat, lon, alt


def cmd_run(args) -> int:
    import signal

    from ..daemon.config import load_threats_file
    from ..daemon.service import Daemon, DaemonOptions

    cfg = config_for_run(args.config, args.connect, args.tlog)
    out_path(args.summary, "--summary")
    goal = parse_goal(args.goal) if args.goal else None
    threats = load_threats_file(args.threats, cfg.region) if args.threats else ()
    daemon = Daemon(cfg, DaemonOptions(goal_lla=goal, threats=threats,
                                       summary_path=Path(args.summary) if args.summary
                                       else None, lockstep=args.lockstep))
    signal.signal(signal.SIGTERM, daemon.request_stop)
    signal.signal(signal.SIGINT, daemon.request_stop)
    return daemon.run()


def register_run(sub) -> None:
    r = sub.add_parser("run", help="the companion-computer replanning daemon",
                       description="Follow the vehicle over MAVLink, ingest THREAT_REPORTs, "
                       "replan each cycle within the time budget and swap the vehicle's "
                       "mission when the flown one became unsafe or a clearly better one "
                       "exists. Stops cleanly on SIGTERM/SIGINT. See docs/operations.md.")
    r.add_argument("--connect", metavar="URL",
                   help="MAVLink URL (udpin:127.0.0.1:14551, udpout:..., tcp:..., /dev/ttyS1); "
                   "overrides link.url of the configuration")
    r.add_argument("--config", metavar="FILE", help="daemon configuration YAML "
                   "(docs/configuration.md); default: the paper's vehicle, origin at home")
    r.add_argument("--threats", metavar="FILE", help="known threats at start (scenario format)")
    r.add_argument("--goal", metavar="LAT,LON,ALT",
                   help="the goal (deg, deg, m AMSL); default: the configuration's, else the "
                   "last waypoint of the mission found on the vehicle")
    r.add_argument("--tlog", metavar="FILE", help="record the session's telemetry log here")
    r.add_argument("--summary", metavar="FILE", help="write a JSON summary at exit")
    r.add_argument("--lockstep", action="store_true",
                   help="simulation only: take the clock from the vehicle's LOCKSTEP_STEP "
                   "messages and answer each with LOCKSTEP_DONE once its work for that time "
                   "is done (docs/protocol.md, 'Lock-step'; the lock-step replay uses it)")
    r.set_defaults(func=cmd_run)
