"""How far ArduPlane SITL banks beyond its ROLL_LIMIT_DEG, over a flight with several turns.

Run: python benchmarks/bench_ardupilot_overshoot.py [--airframe plane-jet] [--limit 40]
     [--turns 60,90,120] [--speedup 10] [--param NAME=VALUE ...]
The plane is flown to the start of the SITL tests' scenario, then sent (set-current, as the
daemon's swaps do) to waypoints that each need a turn of the given angles, left and right, and
the largest |roll| in ATTITUDE around each turn is printed against the limit. The replay's
roll margin (``sim.ardupilot.DEFAULT_ROLL_MARGIN_DEG``) is chosen from these figures
(docs/operations.md, "ArduPilot Plane").
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from sim import ardupilot as ap  # noqa: E402
from sim.replay import free_udp_port  # noqa: E402
from stealth_onboard.link.connection import Connection  # noqa: E402
from stealth_onboard.link.messages import Attitude, MavCmd  # noqa: E402
from stealth_onboard.scenario import load_scenario  # noqa: E402
from tests.sitl._sitl_helpers import SCENARIO_YAML  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--airframe", default="plane-jet", choices=list(ap.AIRFRAMES))
    p.add_argument("--limit", type=float, default=40.0, help="ROLL_LIMIT_DEG to set")
    p.add_argument("--turns", default="60,90,120", help="turn angles, deg")
    p.add_argument("--speedup", type=float, default=None)
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="extra ArduPlane parameter at start (repeat)")
    args = p.parse_args(argv)
    af = ap.AIRFRAMES[args.airframe]
    params = {k: float(v) for k, v in (s.split("=", 1) for s in args.param)}
    work = Path(tempfile.mkdtemp(prefix="ap-overshoot-"))
    (work / "sc.yaml").write_text(SCENARIO_YAML)
    sc = load_scenario(work / "sc.yaml")
    port = free_udp_port()
    roll: list[tuple[float, float]] = []

    def record(m) -> None:
        if isinstance(m, Attitude) and (m.src_system, m.src_component) == (1, 1):
            roll.append((m.time_boot_ms / 1000.0, math.degrees(m.roll_rad)))

    conn = Connection(f"udpin:127.0.0.1:{port}", source_system=250, source_component=190)
    sitl = ap.SitlProcess(ap.check_binary(ap.resolve_binary()), af, ap.home_of(sc), work,
                          args.speedup or af.speedup, {0: f"udpclient:127.0.0.1:{port}"},
                          params=params)
    link = ap.GroundLink(conn, on_message=record)
    try:
        sitl.start()
        ap.get_airborne(link, sc, af)
        link.set_param("ROLL_LIMIT_DEG", args.limit)
        client = link.mission_client()
        print(f"{af.model}, ROLL_LIMIT_DEG {args.limit:g}, extra {params or 'none'}")
        print(f"{'turn':>6} {'side':>5} {'max |roll|':>10} {'over':>6}")
        worst = 0.0
        for ang in (float(a) for a in args.turns.split(",")):
            for side in (1, -1):
                here = ap.local_km(sc, link.position)
                course = math.atan2(link.position.vx_m_s, link.position.vy_m_s)
                c = course + side * math.radians(ang)
                # 3 km away in the new direction, kept inside the region
                tgt = here + 3.0 * np.array([math.cos(c), math.sin(c), 0.0])
                tgt[:2] = np.clip(tgt[:2], sc.region.lo[:2] + 1.0, sc.region.hi[:2] - 1.0)
                tgt[2] = sc.start_km[2]
                items = [ap.home_item(sc),
                         ap._item(sc, 1, MavCmd.NAV_WAYPOINT, tgt)]
                client.upload(items)
                t0 = link.boot_s
                client.set_current(1)
                link.wait(lambda t0=t0: link.boot_s > t0 + 40.0, 60.0, "the turn")
                r = [abs(v) for t, v in roll if t0 <= t <= t0 + 40.0]
                m = max(r) if r else float("nan")
                worst = max(worst, m)
                print(f"{ang:>6.0f} {'left' if side > 0 else 'right':>5} {m:>10.1f} "
                      f"{m - args.limit:>+6.1f}")
        print(f"worst |roll| {worst:.1f} deg at ROLL_LIMIT_DEG {args.limit:g}: "
              f"overshoot {worst - args.limit:+.1f} deg")
    finally:
        sitl.stop()
        conn.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
