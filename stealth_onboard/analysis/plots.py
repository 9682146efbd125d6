"""PNG figures of a comparison, like the paper's Fig. 10-18 (``compare --plots DIR``).

Per scenario, four files ``{scenario}_{figure}.png``:

- ``route3d``: the flown tracks of every algorithm in 3D, original plan dashed, replanning solid
  (Fig. 10, 13, 16 (a, c, e));
- ``routexy``: the same in the x-y plane, one panel per situation, with the radars (known:
  triangles, pop-ups: stars) and their detection-range circles, pop-ups dashed
  (Fig. 10, 13, 16 (b, d, f)); replan takeover points are crosses;
- ``attitude``: course, pitch and roll along the improved A*'s flown track (Fig. 11, 14, 17);
- ``pnet``: P_Net along each algorithm's flown track, one panel per situation, with the 0.4
  high-detection level (Fig. 12, 15, 18).

The detection-range circle is where a radar, over the scenario's s scans, detects the vehicle
with P_D >= 0.5 seen **nose-on** (aspect 0, level: ``RANGE_ASPECT_RAD``), using the scenario's
RCS model. Nose-on is the aspect a vehicle flying toward a radar presents; broadside the
ellipsoid of the paper scenarios is ~1 m^2 and the circle (~25 km) would cover the whole map.

matplotlib is used through its object interface on the Agg canvas (no pyplot, no display);
this module is imported only when plots are asked for.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

from ..physics.detection import HIGH_DETECTION
from ..physics.radar import detection_range_m
from ..scenario import Scenario

RANGE_ASPECT_RAD = 0.0
"""Aspect (rad, 0 = nose-on) of the RCS used for the detection-range circles."""
RANGE_P_D = 0.5

FIGURES = ("route3d", "routexy", "attitude", "pnet")
ATTITUDE_ALGORITHMS = ("improved-astar", "improved-astar-paper")  # first one present is shown
_STYLE = {"original": "--", "replanning": "-"}
_COLORS = {"improved-astar": "tab:blue", "improved-astar-paper": "tab:purple",
           "sas": "tab:green", "dstar": "tab:red"}


def _color(algorithm: str, i: int) -> str:
    return _COLORS.get(algorithm, f"C{i % 10}")


def detection_range_km(scenario: Scenario, threat) -> float:
    """Radius of a threat's circle: P_D = RANGE_P_D over the scenario's scans, nose-on RCS."""
    rcs = float(np.asarray(scenario.rcs(RANGE_ASPECT_RAD, 0.0)))
    return float(detection_range_m(rcs, threat.c1, threat.c2, scenario.scans, RANGE_P_D)) / 1e3


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=110)
    return path


def _radars_xy(ax, scenario: Scenario, rows) -> None:
    for t in scenario.threats:
        r = detection_range_km(scenario, t)
        color = "tab:orange" if t.popup else "0.35"
        ax.add_patch(Circle((t.x_km, t.y_km), r, fill=False, lw=0.8, color=color,
                            ls="--" if t.popup else "-", alpha=0.7))
        ax.plot(t.x_km, t.y_km, marker="*" if t.popup else "^", ms=11 if t.popup else 8,
                color=color, mec="k", mew=0.5, ls="none", zorder=5)
        ax.annotate(t.id, (t.x_km, t.y_km), xytext=(4, 4), textcoords="offset points",
                    fontsize=7)


def _start_goal(ax, scenario: Scenario, three_d: bool = False) -> None:
    s, g = scenario.start_km, scenario.goal_km
    if three_d:
        ax.scatter(*s, marker="o", color="k", s=30)
        ax.scatter(*g, marker="s", color="k", s=30)
    else:
        ax.plot(s[0], s[1], "ko", ms=6, zorder=6)
        ax.plot(g[0], g[1], "ks", ms=6, zorder=6)
        ax.add_patch(Circle(g[:2], scenario.goal_radius_km, fill=False, color="k", lw=0.8))


def _route3d(scenario: Scenario, rows, path: Path) -> Path:
    import mpl_toolkits.mplot3d  # noqa: F401  (registers the 3d projection)

    fig = Figure(figsize=(8.5, 7))
    ax = fig.add_subplot(projection="3d")
    for i, r in enumerate(rows):
        xyz = r.outcome.track.xyz_km
        ax.plot(xyz[:, 0], xyz[:, 1], xyz[:, 2], ls=_STYLE.get(r.situation, "-"),
                color=_color(r.algorithm, i), lw=1.4,
                label=f"{r.algorithm}, {r.situation}")
    for t in scenario.threats:
        ax.scatter(t.x_km, t.y_km, t.z_km, marker="*" if t.popup else "^",
                   color="tab:orange" if t.popup else "0.35", s=60 if t.popup else 35)
    _start_goal(ax, scenario, three_d=True)
    reg = scenario.region
    ax.set_xlim(*reg.x_km)
    ax.set_ylim(*reg.y_km)
    ax.set_zlim(*reg.z_km)
    ax.set_xlabel("x (km, east)")
    ax.set_ylabel("y (km, north)")
    ax.set_zlabel("z (km)")
    ax.set_title(f"{scenario.name}: 3D flown routes (dashed: original plan, solid: replanning)")
    ax.legend(fontsize=7, loc="upper left")
    return _save(fig, path)


def _routexy(scenario: Scenario, rows, path: Path) -> Path:
    situations = list(dict.fromkeys(r.situation for r in rows))
    fig = Figure(figsize=(6.2 * len(situations), 6.4))
    reg = scenario.region
    for k, situation in enumerate(situations):
        ax = fig.add_subplot(1, len(situations), k + 1)
        _radars_xy(ax, scenario, rows)
        for i, r in enumerate(x for x in rows if x.situation == situation):
            xyz = r.outcome.track.xyz_km
            c = _color(r.algorithm, i)
            ax.plot(xyz[:, 0], xyz[:, 1], color=c, lw=1.5, ls=_STYLE.get(situation, "-"),
                    label=f"{r.algorithm} ({r.distance_km:.1f} km, P_h {r.p_h:.3f})")
            wp = r.route_km
            ax.plot(wp[:, 0], wp[:, 1], ".", color=c, ms=4)
            for rec in r.outcome.replans:
                ax.plot(rec.position_km[0], rec.position_km[1], "x", color=c, ms=9, mew=2,
                        zorder=7)
        _start_goal(ax, scenario)
        ax.set_xlim(*reg.x_km)
        ax.set_ylim(*reg.y_km)
        ax.set_aspect("equal")
        ax.set_xlabel("x (km, east)")
        ax.set_ylabel("y (km, north)")
        title = {"original": "original plan (known threats)",
                 "replanning": "replanning at pop-ups (x: takeover)"}.get(situation, situation)
        ax.set_title(f"{scenario.name}: {title}", fontsize=10)
        handles, labels = ax.get_legend_handles_labels()
        handles += [Line2D([], [], marker="^", color="0.35", ls="none", mec="k", mew=0.5),
                    Line2D([], [], marker="*", color="tab:orange", ls="none", ms=10, mec="k",
                           mew=0.5)]
        labels += ["known radar (circle: P_D = 0.5 nose-on)", "pop-up radar (dashed circle)"]
        ax.legend(handles, labels, fontsize=7, loc="lower right", framealpha=0.85)
    fig.tight_layout()
    return _save(fig, path)


def _attitude(scenario: Scenario, rows, path: Path) -> Path | None:
    present = {r.algorithm for r in rows}
    algorithm = next((a for a in ATTITUDE_ALGORITHMS if a in present),
                     rows[0].algorithm if rows else None)
    if algorithm is None:
        return None
    lim = scenario.limits
    fig = Figure(figsize=(9, 8))
    axes = [fig.add_subplot(3, 1, i + 1) for i in range(3)]
    for r in (x for x in rows if x.algorithm == algorithm):
        tr = r.outcome.track
        ls = _STYLE.get(r.situation, "-")
        course = np.rad2deg(np.unwrap(tr.course_rad))
        for ax, y in zip(axes, (course, np.rad2deg(tr.pitch_rad), np.rad2deg(tr.roll_rad)),
                         strict=True):
            ax.plot(tr.s_km, y, ls=ls, lw=1.3, label=r.situation)
        for rec in r.outcome.replans:
            s = float(np.interp(rec.t_s, tr.t_s, tr.s_km))
            for ax in axes:
                ax.axvline(s, color="0.4", lw=0.9, ls=":")
    for ax, lim_deg in zip(axes[1:], (lim.max_pitch_deg, lim.max_roll_deg), strict=True):
        for sign in (1, -1):
            ax.axhline(sign * lim_deg, color="k", lw=0.7, ls="-.")
    axes[0].set_ylabel("course φ (deg,\nfrom east, CCW)")
    axes[1].set_ylabel(f"pitch β (deg)\nlimit ±{lim.max_pitch_deg:g}")
    axes[2].set_ylabel(f"roll θ (deg)\nlimit ±{lim.max_roll_deg:g}")
    axes[2].set_xlabel("distance flown (km)")
    axes[0].set_title(f"{scenario.name}: attitude along the {algorithm} route "
                      "(dotted: replan takeover)")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def _pnet(scenario: Scenario, rows, path: Path) -> Path:
    situations = list(dict.fromkeys(r.situation for r in rows))
    fig = Figure(figsize=(9, 3.6 * len(situations)))
    for k, situation in enumerate(situations):
        ax = fig.add_subplot(len(situations), 1, k + 1)
        for i, r in enumerate(x for x in rows if x.situation == situation):
            ev = r.evaluation
            s = r.outcome.track.s_km
            c = _color(r.algorithm, i)
            ax.plot(s, ev.p_net, color=c, lw=1.2, label=f"{r.algorithm} (P_h {r.p_h:.3f})")
            j = int(np.argmax(ev.p_net)) if len(ev.p_net) else 0
            if len(ev.p_net):
                ax.plot(s[j], ev.p_net[j], "o", color=c, ms=5)
            for rec in r.outcome.replans:
                ax.axvline(float(np.interp(rec.t_s, r.outcome.track.t_s, s)), color=c, lw=0.8,
                           ls=":")
        ax.axhline(HIGH_DETECTION, color="k", lw=0.8, ls="--",
                   label=f"high detection ({HIGH_DETECTION:g})")
        ax.set_ylim(0, 1)
        ax.set_ylabel("P_Net (eq. 12)")
        ax.set_xlabel("distance flown (km)")
        note = " (dotted: replan takeover)" if situation == "replanning" else ""
        ax.set_title(f"{scenario.name}: P_Net of the netted radar along the flown route, "
                     f"{situation}{note}; dot: P_h", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    return _save(fig, path)


def write_plots(rows: Sequence, scenarios: Sequence[Scenario], out_dir) -> list[Path]:
    """Write every figure for every scenario with rows; returns the paths written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for sc in scenarios:
        mine = [r for r in rows if r.scenario == sc.name]
        if not mine:
            continue
        written.append(_route3d(sc, mine, out / f"{sc.name}_route3d.png"))
        written.append(_routexy(sc, mine, out / f"{sc.name}_routexy.png"))
        att = _attitude(sc, mine, out / f"{sc.name}_attitude.png")
        if att is not None:
            written.append(att)
        written.append(_pnet(sc, mine, out / f"{sc.name}_pnet.png"))
    return written


def write_replay_plots(report, scenario_path, out_dir) -> list[Path]:
    """Figures of a SITL replay (``replay --plots DIR``): the flown track in x-y and 3D with the
    radars, the attitude flown (ATTITUDE telemetry) and P_Net along it, with a mark where each
    accepted upload took effect. Files ``{scenario}_replay_{figure}.png``."""
    from types import SimpleNamespace

    from ..scenario import load_scenario
    from .evaluate import evaluate_track

    sc = load_scenario(scenario_path)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    track = report.track
    if track is None or len(track) < 2:
        return []
    ev = evaluate_track(sc, track)
    uploads = []
    summary = Path(report.workdir) / "daemon-summary.json"
    if summary.exists():
        import json

        events = json.loads(summary.read_text()).get("events", [])
        for e in events:
            if e["event"] == "upload_ok":
                t = float(e["t_vehicle_s"])
                p = np.array([np.interp(t, track.t_s, track.xyz_km[:, k]) for k in range(3)])
                uploads.append(SimpleNamespace(t_s=t, position_km=p))
    row = SimpleNamespace(scenario=sc.name, situation="replanning", algorithm="daemon replay",
                          outcome=SimpleNamespace(track=track, replans=uploads),
                          route_km=track.xyz_km[:1], evaluation=ev, p_h=ev.p_h,
                          distance_km=ev.distance_km)
    written = [_routexy(sc, [row], out / f"{sc.name}_replay_routexy.png"),
               _route3d(sc, [row], out / f"{sc.name}_replay_route3d.png"),
               _pnet(sc, [row], out / f"{sc.name}_replay_pnet.png")]
    att = _attitude(sc, [row], out / f"{sc.name}_replay_attitude.png")
    if att is not None:
        written.append(att)
    return written
