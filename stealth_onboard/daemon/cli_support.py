"""What ``stealth-onboard run`` needs beyond parsing: the default configuration, --goal."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

from .config import (
    DaemonConfig,
    DetectionConfig,
    LinkConfig,
    LogConfig,
    check_url,
    load_config,
)
from ..physics.limits import VehicleLimits
from ..physics.rcs import EllipsoidRcs
from ..scenario import Region
from ..validation import FieldError

DEFAULT_REGION = Region((-50.0, 50.0), (-50.0, 50.0), (0.0, 3.0))
"""Without a configuration file: 100 x 100 km around the origin (the vehicle's home), 0-3 km up."""


def default_config(url: str) -> DaemonConfig:
    """The configuration used without ``--config``: the paper's vehicle (500 km/h, 60/60/45
    deg), its ellipsoid RCS, s = 3, rank-K fusion, 1 Hz cycles with 200 ms budgets, the
    :data:`DEFAULT_REGION`, the origin from the vehicle's home, the goal from its mission."""
    return DaemonConfig(source="(defaults)", link=LinkConfig(url=url), limits=VehicleLimits(),
                        region=DEFAULT_REGION,
                        detection=DetectionConfig(EllipsoidRcs(0.3172, 0.1784, 1.003)))


def config_for_run(config_path: str | None, url: str | None, tlog: str | None = None
                   ) -> DaemonConfig:
    """The configuration file (or the defaults), with ``--connect`` and ``--tlog`` applied.
    ``--connect`` is checked as ``link.url`` is; errors name the option."""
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


__all__ = ["DEFAULT_REGION", "LogConfig", "config_for_run", "default_config", "parse_goal"]
