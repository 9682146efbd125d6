"""``--report DIR``: PNG figures of a campaign's rows (matplotlib, Agg backend).

- ``p_h_ecdf.png``: the empirical distribution of P_h per algorithm, one panel per situation
  (the reference too, when it ran), the 0.5 line marked;
- ``success_vs_radars.png``: the share of successful flights against the number of radars,
  per algorithm and situation;
- ``plan_time_vs_radars.png``: planning time per flight against the number of radars (each
  flight a dot, the median per radar count a line; log scale).
Only rows that flew (status ok or deadline) enter the P_h and time figures.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np


def write_report(rows: list[dict], out_dir: str | Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    flown = [r for r in rows if r["status"] in ("ok", "deadline")]
    situations = sorted({r["situation"] for r in rows}) or ["original"]
    algorithms = sorted({r["algorithm"] for r in rows})
    colors = {a: f"C{i}" for i, a in enumerate(algorithms)}
    paths = []

    fig, axes = plt.subplots(1, len(situations), figsize=(5.5 * len(situations), 4.2),
                             squeeze=False)
    for ax, sit in zip(axes[0], situations, strict=True):
        for a in algorithms:
            p = np.sort([r["p_h"] for r in flown if r["algorithm"] == a
                         and r["situation"] == sit])
            if len(p):
                ax.step(p, np.arange(1, len(p) + 1) / len(p), where="post", color=colors[a],
                        label=f"{a} (n={len(p)})")
        ax.axvline(0.5, color="0.5", ls="--", lw=0.8)
        ax.set(xlim=(0, 1), ylim=(0, 1.01), xlabel="P_h (peak P_Net along the flown track)",
               ylabel="share of flights with P_h <= x", title=sit)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
    paths.append(_save(fig, out / "p_h_ecdf.png"))

    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for a in algorithms:
        for j, sit in enumerate(situations):
            by_m: dict[int, list[bool]] = defaultdict(list)
            for r in rows:
                if r["algorithm"] == a and r["situation"] == sit and r.get("n_radars"):
                    by_m[int(r["n_radars"])].append(bool(r.get("success")))
            if by_m:
                m = sorted(by_m)
                ax.plot(m, [100 * np.mean(by_m[k]) for k in m], marker="o", ms=3,
                        color=colors[a], ls=("-", "--", ":")[j % 3], label=f"{a} {sit}")
    ax.set(xlabel="number of radars", ylabel="success (goal, no breach), %", ylim=(-2, 102))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    paths.append(_save(fig, out / "success_vs_radars.png"))

    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for a in algorithms:
        for j, sit in enumerate(situations):
            pts = [(int(r["n_radars"]), r["runtime_s"]) for r in flown
                   if r["algorithm"] == a and r["situation"] == sit and r["runtime_s"]]
            if not pts:
                continue
            m, t = np.array(pts).T
            ax.scatter(m + (j - 0.5) * 0.15, t, s=6, alpha=0.4, color=colors[a])
            ms = np.unique(m)
            ax.plot(ms, [np.median(t[m == k]) for k in ms], color=colors[a],
                    ls=("-", "--", ":")[j % 3], label=f"{a} {sit} (median)")
    ax.set(xlabel="number of radars", ylabel="planning time per flight, s", yscale="log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    paths.append(_save(fig, out / "plan_time_vs_radars.png"))
    return paths


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
