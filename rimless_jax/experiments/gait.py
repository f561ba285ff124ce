"""Paper §3.5 and §4.1: the nominal gait on Table 1, and the paper's (φ0, θ̇*) pair.

Three questions, each answered with the exact (closed-form) tools and the integrated model:

* the nominal gait of the procedure (eq. 13 minimised, lower bound raised to the walking
  boundary) on level ground, with its energetics;
* the gait at the paper's own φ0 (``model.paper.PHI0_DEG``) on level ground;
* which slope, if any, reproduces the paper's pair (φ0, θ̇*) (``model.paper``)
  (``gait.paper_pair_analysis``), and the torso angle that minimises the *true* cost of
  transport (``design.cot_optimal_torso_angle``) beside eq. (13)'s φ*.
"""

from __future__ import annotations

import math
from pathlib import Path

from rimless_jax.design.gait_opt import cot_optimal_torso_angle
from rimless_jax.experiments.io import write_json
from rimless_jax.experiments.report import seed_number
from rimless_jax.gait.summary import nominal_gait_summary
from rimless_jax.gait.sweep import paper_pair_analysis
from rimless_jax.model import WheelParams, paper
from rimless_jax.poincare import find_gait


def run(out_dir: str | Path, quick: bool = False) -> dict:
    p = WheelParams()
    level = nominal_gait_summary(p).report()
    cyc = find_gait(paper.PHI0, p)
    pair = paper_pair_analysis(paper.PHI0_DEG, paper.THETA_DOT_STAR, p)
    cot = cot_optimal_torso_angle(p)
    phi_deg, thd = paper.PHI0_DEG, seed_number(paper.THETA_DOT_STAR)
    verdict = (
        f"The procedure's φ0 equals {phi_deg}° only on the slope where φ_min = {phi_deg}° "
        f"({math.degrees(pair.slope_boundary):.4f}°), and there θ̇* = {pair.theta_dot_at_boundary:.4f} rad/s, "
        f"not {thd}; θ̇*({phi_deg}°) = {thd} needs slope {math.degrees(pair.slope_theta_dot):.4f}°, where the "
        f"procedure gives φ0 = {math.degrees(pair.phi0_at_slope_theta_dot):.3f}°: "
        + ("the pair is reproduced" if pair.pair_reproducible else "no slope reproduces the pair under our model")
    )
    out = {
        "level": level,
        "paper_phi_level": {
            "phi": paper.PHI0,
            "theta_dot": float(cyc.theta_dot),
            "multiplier": complex(cyc.multipliers[0]).real,
            "period": float(cyc.period),
            "speed": float(cyc.speed),
        },
        "paper_pair": {**pair.report(), "slope_for_theta_dot": pair.slope_theta_dot, "verdict": verdict},
        "cot_optimal": {
            "phi": cot.phi, "cost_of_transport": cot.cost_of_transport, "speed": cot.speed,
            "active": cot.active, "projected_gradient": cot.projected_gradient,
            "phi_star": cot.phi_star, "cost_of_transport_at_phi_star": cot.cost_of_transport_at_phi_star,
        },
        "notes": [
            "The paper does not state its slope. " + verdict + ".",
            "Eq. (13)'s minimiser φ* does not depend on the slope (Ξ has no γ in it); the true cost of "
            "transport is increasing in φ over the walking range, so its optimum is the lowest walking "
            "torso angle (the stall boundary), not φ*.",
        ],
    }
    write_json(Path(out_dir) / "gait.json", out)
    return out
