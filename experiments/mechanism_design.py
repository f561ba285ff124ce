"""CoT-optimal torso angle and gradient-based mechanism design (paper Remark 1, and beyond).

``python experiments/mechanism_design.py [--quick] [--out DIR]`` writes
``mechanism_design.json`` and ``mechanism_design.png``; ``run(out_dir, quick)`` returns the
key numbers (``rimless-jax reproduce`` calls it).

* CoT-optimal φ on level ground (no speed requirement, and at 0.35 m/s) against eq. (13)'s φ*.
* (a) Remark 1: l1, l2 minimising the mean of ‖I − Ξ₂(φ)‖² over φ* ± 5°.
* (b) (full run only) l1, l2 minimising the cost of transport at 0.3 m/s.
Each optimum comes with its verification (projected-gradient norm, ±δ perturbations, grid).
"""

import argparse

from rimless_jax.experiments.mechanism_design import run

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="results/mechanism_design")
    a = ap.parse_args()
    r = run(a.out, a.quick)
    g = r["gait"]
    print(f"CoT-optimal phi (level): {g['free']['phi_deg']:.5f} deg ({g['free']['active']}), CoT "
          f"{g['free']['cost_of_transport']:.6f} vs {g['free']['cost_of_transport_at_phi_star']:.6f} at phi* = "
          f"{g['free']['phi_star_deg']:.5f} deg; at v >= 0.35: {g['speed_0.35']['phi_deg']:.5f} deg, CoT "
          f"{g['speed_0.35']['cost_of_transport']:.6f}")
    for key in ("impact_design", "cot_design"):
        if key in r:
            d = r[key]
            print(f"{key}: {d['optimum']} value {d['value_before']:.6e} -> {d['value_after']:.6e}, "
                  f"verified {d['verified']} (pg {d['projected_gradient']:.1e}, grid min {d['landscape_min']:.6e})")
    print(f"wrote {a.out}/mechanism_design.{{json,png}} ({r['seconds']:.1f} s)")
