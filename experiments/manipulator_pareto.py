"""Thesis Fig. 3.2 / Table 3.3: ``python experiments/manipulator_pareto.py [--quick] [--out DIR]``.

A thin caller of :func:`rimless_jax.experiments.manipulator.run` (also a stage of
``rimless-jax reproduce``).
"""

import argparse

from rimless_jax.experiments.manipulator import run

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--points", type=int, default=None, help="Pareto points (default 101; 21 with --quick)")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="results/manipulator")
    a = ap.parse_args()
    d = run(a.out, a.quick, a.points)
    print(f"wrote {a.out}/pareto.png and pareto.json ({d['seconds']:.1f} s)")
