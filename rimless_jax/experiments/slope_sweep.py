"""Slope sweep of the energy-optimal nominal gait (paper §3.5) and the paper's (φ0, θ̇*) pair.

``python experiments/slope_sweep.py [--quick] [--out DIR]`` writes ``slope_sweep.csv``,
``slope_sweep.json`` and ``slope_sweep.png``. ``run(out_dir, quick)`` returns the key
numbers (``rimless-jax reproduce`` calls it). γ from −2° to +5° in 0.05° steps (0.5° with
``--quick``); every number from the closed-form cycle, and, in the full run, the level-ground
gait and three sweep points re-solved by Newton on the integrated map as a cross-check.
"""

from __future__ import annotations

import io
import math
import time
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from rimless_jax.experiments.io import atomic_write_bytes, save_figure, write_json  # noqa: E402
from rimless_jax.gait import PaperPairAnalysis, SlopeSweep, nominal_gait, paper_pair_analysis, slope_sweep  # noqa: E402
from rimless_jax.model import WheelParams, paper, with_fields  # noqa: E402
from rimless_jax.poincare import find_gait  # noqa: E402

COLUMNS = ("slope_deg", "phi_star_deg", "phi_min_deg", "phi0_deg", "on_boundary", "theta_dot", "period",
           "speed", "energy_lost", "motor_positive_work", "cost_of_transport")


def _table(s: SlopeSweep) -> dict:
    deg = np.degrees
    return {
        "slope_deg": deg(s.slope), "phi_star_deg": deg(s.phi_star), "phi_min_deg": deg(s.phi_min),
        "phi0_deg": deg(s.phi0), "on_boundary": s.on_boundary.astype(int), "theta_dot": s.theta_dot,
        "period": s.period, "speed": s.speed, "energy_lost": s.energy_lost,
        "motor_positive_work": s.motor_positive_work, "cost_of_transport": s.cost_of_transport,
    }


def _csv(t: dict) -> bytes:
    buf = io.StringIO()
    buf.write(",".join(COLUMNS) + "\n")
    for i in range(len(t["slope_deg"])):
        buf.write(",".join(f"{t[c][i]:.12g}" for c in COLUMNS) + "\n")
    return buf.getvalue().encode()


def _figure(t: dict, pair: PaperPairAnalysis):
    g = t["slope_deg"]
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.2))
    ax[0].plot(g, t["phi_star_deg"], "--", label=r"$\varphi^*$ (eq. 13)")
    ax[0].plot(g, t["phi_min_deg"], ":", label=r"$\varphi_{min}$ (walking boundary)")
    ax[0].plot(g, t["phi0_deg"], "-", lw=2, label=r"$\varphi_0$ (constrained optimum)")
    ax[0].plot(math.degrees(pair.slope_boundary), math.degrees(pair.phi_paper), "ko", ms=4,
               label=r"$\varphi_{min}=%s°$" % paper.PHI0_DEG)
    ax[0].set(xlabel="slope γ [deg]", ylabel="torso angle [deg]", title="nominal torso angle")
    ax[0].legend(fontsize=8)
    ax[1].plot(g, -t["theta_dot"], label=r"$-\dot\theta^*$ [rad/s]")
    ax[1].plot(g, t["speed"], label="hip speed [m/s]")
    ax[1].set(xlabel="slope γ [deg]", ylabel="rad/s, m/s (see legend)", title="nominal gait")
    ax[1].legend(fontsize=8)
    ax[2].plot(g, t["energy_lost"], label="energy lost / impact [J]")
    ax[2].plot(g, t["motor_positive_work"], label="motor positive work / step [J]")
    ax[2].plot(g, 10 * t["cost_of_transport"], label="10 × cost of transport")
    ax[2].set(xlabel="slope γ [deg]", ylabel="J (cost of transport ×10: dimensionless)", title="energetics per step")
    ax[2].legend(fontsize=8)
    fig.tight_layout()
    return fig


def _cross_check(slopes_rad, phi0, theta_dot) -> float:
    """max |θ̇*(closed form) − θ̇*(Newton on the integrated map)| over the given sweep points."""
    err = 0.0
    for g, ph, th in zip(slopes_rad, phi0, theta_dot):
        c = find_gait(float(ph), with_fields(WheelParams(), slope=float(g)))
        err = max(err, abs(float(c.theta_dot) - float(th)))
    return err


def run(out_dir, quick: bool = False) -> dict:
    """Sweep, write CSV/JSON/PNG into ``out_dir``, return the key numbers."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    step = 0.5 if quick else 0.05
    slopes_deg = np.round(np.arange(-2.0, 5.0 + 1e-9, step), 10)
    s = slope_sweep(np.radians(slopes_deg))
    t = _table(s)
    pair = paper_pair_analysis()
    i0 = int(np.argmin(np.abs(slopes_deg)))
    level = {k: float(t[k][i0]) for k in COLUMNS}
    res = {
        "level_ground": level,
        "paper_pair": pair.report(),
        "n_slopes": int(slopes_deg.size),
        "max_balance_residual": float(np.max(np.abs(s.balance_residual))),
        "phi_star_deg": float(t["phi_star_deg"][0]),
    }
    if not quick:
        ng = nominal_gait(WheelParams())
        res["level_ground_integrated"] = {"phi0": ng.phi0, "theta_dot": float(ng.cycle.theta_dot),
                                          "period": float(ng.cycle.period), "speed": float(ng.cycle.speed)}
        idx = [0, slopes_deg.size // 2, slopes_deg.size - 1]
        res["max_theta_dot_error_vs_integrated"] = _cross_check(s.slope[idx], s.phi0[idx], s.theta_dot[idx])
    atomic_write_bytes(out / "slope_sweep.csv", _csv(t))
    write_json(out / "slope_sweep.json", {"columns": {k: t[k] for k in COLUMNS}, **res})
    save_figure(_figure(t, pair), out / "slope_sweep.png")
    res["seconds"] = time.perf_counter() - t0
    res["figures"] = ['slope_sweep.png']
    return res
