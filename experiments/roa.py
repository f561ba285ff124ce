"""Paper Fig. 4: ``python experiments/roa.py [--quick] [--out DIR]``.

A thin caller of :func:`rimless_jax.experiments.roa.run` (a stage of ``rimless-jax reproduce``).
"""

import argparse
import json

from rimless_jax.experiments.roa import run

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="results/roa")
    a = ap.parse_args()
    print(json.dumps(run(a.out, a.quick), indent=1))
