"""Slope sweep of the energy-optimal nominal gait (paper §3.5) and the paper's (φ0, θ̇*) pair.

``python experiments/slope_sweep.py [--quick] [--out DIR]`` writes ``slope_sweep.csv``,
``slope_sweep.json`` and ``slope_sweep.png``. ``run(out_dir, quick)`` returns the key
numbers (``rimless-jax reproduce`` calls it). γ from −2° to +5° in 0.05° steps (0.5° with
``--quick``); every number from the closed-form cycle, and, in the full run, the level-ground
gait and three sweep points re-solved by Newton on the integrated map as a cross-check.
"""

import argparse
import math

from rimless_jax.experiments.slope_sweep import run

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="results/slope_sweep")
    a = ap.parse_args()
    r = run(a.out, a.quick)
    lv, pp = r["level_ground"], r["paper_pair"]
    print(f"level ground: phi* = {lv['phi_star_deg']:.5f} deg, phi_min = {lv['phi_min_deg']:.5f} deg, "
          f"phi0 = {lv['phi0_deg']:.5f} deg, theta_dot* = {lv['theta_dot']:.6f} rad/s, CoT = {lv['cost_of_transport']:.6f}")
    print(f"paper pair: phi_min(gamma) = 18.26 deg at gamma = {math.degrees(pp['slope_boundary']):.6f} deg "
          f"(theta_dot* there {pp['theta_dot_at_boundary']:.4f}); theta_dot*(18.26) = -0.65 at gamma = "
          f"{math.degrees(pp['slope_theta_dot']):.6f} deg where phi0 = {math.degrees(pp['phi0_at_slope_theta_dot']):.4f} deg; "
          f"reproducible: {pp['pair_reproducible']}")
    print(f"wrote {a.out}/slope_sweep.{{csv,json,png}} ({r['seconds']:.1f} s)")
