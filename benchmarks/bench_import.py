"""Import time of the package and of the libraries under it, each in fresh processes.

    python benchmarks/bench_import.py [--rounds 3]

Every CLI command, test worker and ``reproduce`` stage worker pays its imports once; this prints
the median over fresh processes of the time to import each module (its own dependencies
included, numpy already imported for the rows below it), and the versions. Why it exists:
ml_dtypes 0.7.0 registers its ufunc loops one by one into numpy's loop lists (PyUFunc_AddLoop
compares each new loop with the ones already there, ``perf record``), which took 1.0 s per import on
this 2-core AMD EPYC VM (0.6.0: 0.006-0.017 s), about a fifth of a cold ``rimless-jax cycle``; pyproject pins
``ml_dtypes<0.7`` until a release is fast again (rerun this to check a new one).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys

MODULES = ["numpy", "ml_dtypes", "jax", "equinox", "diffrax", "optimistix", "rimless_jax.poincare", "rimless_jax.cli"]


def _seconds(module: str) -> float:
    code = ("import time, numpy; t = time.perf_counter(); import " + module +
            "; print(time.perf_counter() - t)")
    if module == "numpy":
        code = "import time; t = time.perf_counter(); import numpy; print(time.perf_counter() - t)"
    return float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    from importlib.metadata import version

    print("versions: " + ", ".join(f"{m} {version(m)}" for m in ("numpy", "ml_dtypes", "jax", "jaxlib", "equinox", "diffrax")))
    for m in MODULES:
        ts = [_seconds(m) for _ in range(args.rounds)]
        print(f"{m:24s} {statistics.median(ts):7.3f} s  (median of {args.rounds}; min {min(ts):.3f})")


if __name__ == "__main__":
    main()
