"""``manipulator`` subcommand: Table 3.3 and the Pareto front of thesis Fig. 3.2.

JSON keys: ``kinematic`` and ``dynamic`` (each ``l1, l2, GII, GDI``, ...), ``loose_or_invalid``
(indices of designs not tight or not valid), ``pareto`` (N points ``[GII, GDI]``), ``seconds``.
"""

from __future__ import annotations

import argparse
import time

from rimless_jax.cli.common import add_json_argument, print_json
from rimless_jax.model import paper

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``manipulator`` subcommand to an argparse subparsers object."""
    p = subparsers.add_parser(
        "manipulator",
        help="SOS design of a two-link manipulator (thesis ch. 3): Table 3.3 and Pareto front",
        description="Certified GII/GDI designs of a planar two-link arm by sum-of-squares (cvxpy + Clarabel).",
    )
    n = paper.THESIS_PARETO_POINTS
    p.add_argument("--pareto", type=int, default=n, metavar="N", help=f"Pareto points (>= 2, default {n})")
    add_json_argument(p, "print JSON instead of a table")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Compute Table 3.3 and the front; print a table or JSON; return the exit status."""
    from rimless_jax.manipulator.api import Designer, gamma_schedule

    n = args.pareto
    gamma_schedule(n)  # raises RimlessError for bad N before any work
    t0 = time.perf_counter()
    designer = Designer()
    front = designer.pareto(n)
    kin, dyn = front.designs[0], front.designs[-1]  # γ = 0 and γ = 1
    seconds = time.perf_counter() - t0
    if args.json:
        print_json({
            "kinematic": kin.report(),
            "dynamic": dyn.report(),
            "loose_or_invalid": [i for i, d in enumerate(front.designs) if not (d.tight and d.valid)],
            "inaccurate": [i for i, d in enumerate(front.designs) if not d.accurate],
            "pareto": front.points.tolist(),
            "seconds": seconds,
        })
        return 0
    print("Table 3.3 (SOS bounds, verified by sampling)" + ("" if kin.accurate and dyn.accurate else "; INACCURATE SDP: approximate"))
    print(f"{'':6s} {'kinematic':>12s} {'dynamic':>12s}")
    for key in ("GII", "GDI", "l1", "l2"):
        print(f"{key:6s} {kin.summary()[key]:12.5f} {dyn.summary()[key]:12.5f}")
    loose = [d for d in front.designs if not (d.tight and d.valid)]
    inaccurate = [d for d in front.designs if not d.accurate]
    print(f"Pareto front: {n} points in {front.seconds:.2f} s; "
          f"{'all tight' if not loose else f'{len(loose)} loose/invalid'} (tol {designer.tol:g}); "
          f"{'all SDPs accurate' if not inaccurate else f'{len(inaccurate)} inaccurate SDP solve(s): approximate, not certified'}")
    k = front.tradeoff_index()
    d = front.designs[k]
    print(f"trade-off design: gamma={d.gamma:.4f} l1={d.l1:.5f} l2={d.l2:.5f} GII={d.GII:.5f} GDI={d.GDI:.5f}")
    print(f"total {seconds:.2f} s")
    return 0
