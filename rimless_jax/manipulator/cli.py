"""``manipulator`` subcommand: Table 3.3 and the Pareto front of Fig. 3.2.

Wiring (done by the main CLI)::

    sub = parser.add_subparsers(dest="command")
    rimless_jax.manipulator.cli.register(sub)   # sets func=run on the subparser
    args = parser.parse_args(); sys.exit(args.func(args))

JSON keys: ``kinematic`` and ``dynamic`` (each ``l1, l2, GII, GDI``), ``pareto`` (N points
``[GII, GDI]``), ``seconds``.  Errors are raised as RimlessError for the main CLI to print.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``manipulator`` subcommand to an argparse subparsers object."""
    p = subparsers.add_parser(
        "manipulator",
        help="SOS design of a two-link manipulator (thesis ch. 3): Table 3.3 and Pareto front",
        description="Certified GII/GDI designs of a planar two-link arm by sum-of-squares (cvxpy + Clarabel).",
    )
    p.add_argument("--pareto", type=int, default=101, metavar="N", help="Pareto points (>= 2, default 101)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Compute Table 3.3 and the front; print a table or JSON; return the exit status."""
    from rimless_jax.manipulator.api import Designer, gamma_schedule  # heavy imports on demand

    n = args.pareto
    gamma_schedule(n)  # raises RimlessError for bad N before any work
    t0 = time.perf_counter()
    designer = Designer()
    front = designer.pareto(n)
    kin, dyn = front.designs[0], front.designs[-1]  # γ = 0 and γ = 1
    seconds = time.perf_counter() - t0
    if args.json:
        out = {
            "kinematic": kin.report(),
            "dynamic": dyn.report(),
            "loose_or_invalid": [i for i, d in enumerate(front.designs) if not (d.tight and d.valid)],
            "pareto": front.points.tolist(),
            "seconds": seconds,
        }
        json.dump(out, sys.stdout)
        sys.stdout.write("\n")
        return 0
    print("Table 3.3 (SOS, certified and verified by sampling)")
    print(f"{'':6s} {'kinematic':>12s} {'dynamic':>12s}")
    for key in ("GII", "GDI", "l1", "l2"):
        print(f"{key:6s} {kin.summary()[key]:12.5f} {dyn.summary()[key]:12.5f}")
    loose = [d for d in front.designs if not (d.tight and d.valid)]
    print(f"Pareto front: {n} points in {front.seconds:.2f} s; "
          f"{'all tight' if not loose else f'{len(loose)} loose/invalid'} (tol {designer.tol:g})")
    k = front.tradeoff_index()
    d = front.designs[k]
    print(f"trade-off design: gamma={d.gamma:.4f} l1={d.l1:.5f} l2={d.l2:.5f} GII={d.GII:.5f} GDI={d.GDI:.5f}")
    print(f"total {seconds:.2f} s")
    return 0
