"""Fig. 3, actual cycles, Remark 2, varying slope + GIF:
``python experiments/closed_loop.py [--quick] [--out DIR]``.

A thin caller of :func:`rimless_jax.experiments.closed_loop.run` (a stage of
``rimless-jax reproduce``).
"""

import argparse
import json

from rimless_jax.experiments.closed_loop import run

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="results/closed_loop")
    a = ap.parse_args()
    d = run(a.out, a.quick)
    print(json.dumps({k: d[k] for k in d if k != "runs"} | {"runs": {k: {kk: v[kk] for kk in ("status", "final_theta_dot", "motor_work_per_step")} for k, v in d["runs"].items()}}, indent=1, default=str)[:4000])
