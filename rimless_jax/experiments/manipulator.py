"""Thesis Fig. 3.2 and Table 3.3: SOS Pareto front of GII vs GDI with three designs drawn.

The extremes are γ = 0 (best GII, diamond) and γ = 1 (best trace-GDI, star); the square is
the equal-trade-off design (``ParetoFront.tradeoff_index``). Insets draw each arm at its
worst-case configuration θ2 = 60°, θ1 − θ2 = 60° (|cos(θ1 − θ2)| = ε). Writes
``pareto.png`` and ``pareto.json``.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rimless_jax.experiments.io import save_figure, write_json  # noqa: E402
from rimless_jax.manipulator import pareto_front  # noqa: E402
from rimless_jax.model import paper  # noqa: E402


def _draw_arm(ax, l1: float, l2: float, marker: str, title: str) -> None:
    th2 = np.deg2rad(60.0)
    th1 = th2 + np.arccos(0.5)
    p1 = l1 * np.array([np.cos(th1), np.sin(th1)])
    p2 = p1 + l2 * np.array([np.cos(th2), np.sin(th2)])
    ax.plot([0, p1[0], p2[0]], [0, p1[1], p2[1]], "-o", color="k", ms=3)
    ax.plot(*p2, marker, color="C3", ms=7)
    ax.set_title(title, fontsize=7)
    ax.set_aspect("equal")
    ax.set_xlim(-0.35, 0.35)
    ax.set_ylim(-0.05, 0.45)
    ax.set_xticks([])
    ax.set_yticks([])


def run(out_dir: str | Path, quick: bool = False, points: int | None = None) -> dict:
    """Solve the front (``model.paper.THESIS_PARETO_POINTS``; 21 with ``quick``), draw Fig. 3.2, return Table 3.3."""
    front = pareto_front(points or (21 if quick else paper.THESIS_PARETO_POINTS))
    pts = front.points
    k = front.tradeoff_index()
    picks = [(0, "D", "best GII"), (k, "s", "trade-off"), (len(pts) - 1, "*", "best GDI")]

    fig = plt.figure(figsize=(7.5, 5.0))
    ax = fig.add_axes([0.1, 0.1, 0.58, 0.82])
    ax.plot(pts[:, 0], pts[:, 1], ".-", color="C0", ms=3, lw=0.8, label=f"SOS front ({len(pts)} γ)")
    for i, mk, name in picks:
        d = front.designs[i]
        ax.plot(d.GII, d.GDI, mk, color="C3", ms=9, label=f"{name}: l=({d.l1:.3f}, {d.l2:.3f}) m")
    ax.set_xlabel("GII (certified)")
    ax.set_ylabel("GDI (certified)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower left")
    for j, (i, mk, name) in enumerate(picks):
        d = front.designs[i]
        sub = fig.add_axes([0.72, 0.70 - 0.31 * j, 0.26, 0.21])
        _draw_arm(sub, d.l1, d.l2, mk, f"{name}\nGII={d.GII:.4f} GDI={d.GDI:.4f}")

    out = Path(out_dir)
    save_figure(fig, out / "pareto.png")
    kin, dyn = front.designs[0], front.designs[-1]
    data = {
        "table_3_3": {"kinematic": kin.to_dict(), "dynamic": dyn.to_dict()},
        "gamma": front.gammas.tolist(),
        "pareto": pts.tolist(),
        "designs": [d.to_dict() for d in front.designs],
        "picks": {name: int(i) for i, _, name in picks},
        "all_tight": all(d.tight and d.valid for d in front.designs),
        "seconds": front.seconds,
        "figures": ["pareto.png"],
    }
    write_json(out / "pareto.json", data)
    return data
