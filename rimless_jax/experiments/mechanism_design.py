"""CoT-optimal torso angle and gradient-based mechanism design (paper Remark 1, and beyond).

``python experiments/mechanism_design.py [--quick] [--out DIR]`` writes
``mechanism_design.json`` and ``mechanism_design.png``; ``run(out_dir, quick)`` returns the
key numbers (``rimless-jax reproduce`` calls it).

* CoT-optimal φ on level ground (no speed requirement, and at 0.35 m/s) against eq. (13)'s φ*.
* (a) Remark 1: l1, l2 minimising the mean of ‖I − Ξ₂(φ)‖² over φ* ± 5°.
* (b) (full run only) l1, l2 minimising the cost of transport at 0.3 m/s.
Each optimum comes with its verification (projected-gradient norm, ±δ perturbations, grid).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from rimless_jax.design import (  # noqa: E402
    cot_at_speed, cot_optimal_torso_angle, cot_speed_grid, design_for_cot, design_for_impact, mean_impact_objective,
)
from rimless_jax.design.mechanism import compiled_value  # noqa: E402
from rimless_jax.experiments.io import save_figure, write_json  # noqa: E402
from rimless_jax.model import WheelParams  # noqa: E402

BOX_A = dict(lower=(0.15, 0.01), upper=(0.40, 0.15))
BOX_B = dict(lower=(0.20, 0.03), upper=(0.35, 0.10))
SPEED_B = 0.3


def _gait_opt() -> dict:
    p = WheelParams()
    out = {}
    for key, v in (("free", None), ("speed_0.35", 0.35)):
        r = cot_optimal_torso_angle(p, speed=v)
        out[key] = {"phi": r.phi, "phi_deg": math.degrees(r.phi), "cost_of_transport": r.cost_of_transport,
                    "speed": r.speed, "active": r.active, "projected_gradient": r.projected_gradient,
                    "phi_star_deg": math.degrees(r.phi_star),
                    "cost_of_transport_at_phi_star": r.cost_of_transport_at_phi_star,
                    "speed_at_phi_star": r.speed_at_phi_star}
    lo, hi = out["free"]["phi"], math.pi / 2 - 1e-9
    phis = np.linspace(lo, hi, 257)
    cot, speed = cot_speed_grid(jnp.asarray(phis), p)
    curve = {"phi_deg": np.degrees(phis), "cost_of_transport": np.asarray(cot), "speed": np.asarray(speed)}
    return out, curve


def _landscape(fun, args, box, n):
    g1 = np.linspace(box["lower"][0], box["upper"][0], n)
    g2 = np.linspace(box["lower"][1], box["upper"][1], n)
    X = np.stack(np.meshgrid(g1, g2, indexing="xy"), -1).reshape(-1, 2)
    f = jax.jit(jax.vmap(lambda x: fun(x, args))) if fun is mean_impact_objective else None
    vals = np.asarray(f(jnp.asarray(X))) if f else np.array([float(compiled_value(cot_at_speed)(jnp.asarray(x), args)) for x in X])
    return g1, g2, vals.reshape(n, n)


def _figure(curve, gait, land_a, res_a, land_b, res_b):
    k = 3 if land_b is not None else 2
    fig, ax = plt.subplots(1, k, figsize=(5 * k, 4.2))
    ax[0].plot(curve["phi_deg"], curve["cost_of_transport"])
    ax[0].axvline(gait["free"]["phi_star_deg"], ls="--", c="k", lw=0.8, label=r"$\varphi^*$ (eq. 13)")
    ax[0].plot(gait["free"]["phi_deg"], gait["free"]["cost_of_transport"], "o", label="CoT optimum (no speed)")
    ax[0].plot(gait["speed_0.35"]["phi_deg"], gait["speed_0.35"]["cost_of_transport"], "s", label="CoT optimum, v ≥ 0.35")
    ax[0].set(xlabel="torso angle φ [deg]", ylabel="cost of transport [1]", title="level ground, Table 1")
    ax[0].legend(fontsize=8)
    for a, land, res, title in ((ax[1], land_a, res_a, "(a) mean ‖I − Ξ₂‖² over φ* ± 5°"),
                                (ax[2] if k == 3 else None, land_b, res_b, f"(b) CoT at {SPEED_B} m/s")):
        if a is None:
            continue
        g1, g2, v = land
        cs = a.contourf(g1, g2, np.where(np.isfinite(v), v, np.nan), 30)
        # both objectives are dimensionless: ‖I − Ξ₂‖²_F and the cost of transport
        fig.colorbar(cs, ax=a, label="objective [1]")
        a.plot(res["start"]["l1"], res["start"]["l2"], "w^", label="Table 1")
        a.plot(res["optimum"]["l1"], res["optimum"]["l2"], "r*", ms=14, label="optimum", clip_on=False, zorder=5)
        a.set(xlabel="l1 [m]", ylabel="l2 [m]", title=title)
        a.legend(fontsize=8)
    fig.tight_layout()
    return fig


def run(out_dir, quick: bool = False) -> dict:
    t0 = time.perf_counter()
    out = Path(out_dir)
    gait, curve = _gait_opt()
    ra = design_for_impact(**BOX_A)
    res_a = ra.report()
    args_a = (WheelParams(), ("l1", "l2"), jnp.asarray(res_a["phi_range"][0]),
              jnp.asarray(res_a["phi_range"][1]))
    land_a = _landscape(mean_impact_objective, args_a, BOX_A, 61)
    res_a["landscape_min"] = float(np.min(land_a[2]))
    res = {"gait": gait, "impact_design": res_a}
    land_b = None
    res_b = None
    if not quick:
        rb = design_for_cot(speed=SPEED_B, **BOX_B)
        res_b = rb.report()
        land_b = _landscape(cot_at_speed, (WheelParams(), ("l1", "l2"), jnp.asarray(SPEED_B)),
                            BOX_B, 21)
        res_b["landscape_min"] = float(np.nanmin(np.where(np.isfinite(land_b[2]), land_b[2], np.nan)))
        res["cot_design"] = res_b
    write_json(out / "mechanism_design.json", {**res, "cot_curve": curve})
    save_figure(_figure(curve, gait, land_a, res_a, land_b, res_b), out / "mechanism_design.png")
    res["seconds"] = time.perf_counter() - t0
    res["figures"] = ['mechanism_design.png']
    return res
