"""Table 2, K and Fig. 2: ``python experiments/controller_design.py [--quick] [--out DIR]``.

A thin caller of :func:`rimless_jax.experiments.controller_design.run` (a stage of
``rimless-jax reproduce``).
"""

import argparse
import json

from rimless_jax.experiments.controller_design import run

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="results/controllers")
    a = ap.parse_args()
    d = run(a.out, a.quick)
    print(json.dumps({k: d[k] for k in ("A_fit", "B_fit", "A_true", "B_true", "K", "seconds")}, indent=1))
