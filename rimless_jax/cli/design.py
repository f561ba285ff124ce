"""``design`` subcommand: gradient-based mechanism design (paper Remark 1, and beyond).

JSON keys: ``objective``, ``names``, ``optimum`` {name: value}, ``start``, ``value_before``,
``value_after``, ``grid_best``, ``iterations``, ``projected_gradient``,
``perturbation_ok``, ``best_perturbation_gain``, ``verified``, ``phi_min`` and, for ``impact``,
``phi_range``/``worst_case``; for ``cot``, ``phi``/``speed``/``theta_dot``/``required_speed``.
"""

from __future__ import annotations

import argparse
import math

from rimless_jax.cli.common import (
    add_json_argument,
    add_set_argument,
    add_slope_argument,
    number_list,
    positive_float,
    print_json,
    wheel_params,
)
from rimless_jax.errors import RimlessError

__all__ = ["register", "run"]

DEFAULT_BOX = {"l1": (0.15, 0.40), "l2": (0.01, 0.15)}
"""Default (lower, upper) bounds [m] of the design variables that have one."""


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``design`` subcommand."""
    p = subparsers.add_parser(
        "design",
        help="optimise link lengths (and other parameters) in a box: impact loss or cost of transport",
        description="Projected-gradient (optax) mechanism design with exact gradients through the impact map "
        "(--objective impact, Remark 1) or through the limit cycle (--objective cot at --speed).",
    )
    p.add_argument("--objective", choices=("impact", "cot"), default="impact")
    p.add_argument("--names", default="l1,l2", help="comma-separated design variables (l1,l2,m1,m2,I1,I2)")
    p.add_argument("--lower", default=None, help="comma-separated lower bounds (default 0.15,0.01 for l1,l2)")
    p.add_argument("--upper", default=None, help="comma-separated upper bounds (default 0.40,0.15 for l1,l2)")
    p.add_argument("--speed", type=positive_float, default=0.3, help="required hip speed > 0 [m/s] for --objective cot")
    p.add_argument("--phi-range-deg", default=None, help="a,b torso-angle range [deg] for --objective impact")
    p.add_argument("--max-iter", type=int, default=500)
    add_slope_argument(p)
    add_set_argument(p, "override a base parameter")
    add_json_argument(p)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Optimise the mechanism; print a summary or JSON; return the exit status."""
    from rimless_jax.design.mechanism import design_for_cot, design_for_impact

    params = wheel_params(args)
    names = tuple(n.strip() for n in args.names.split(",") if n.strip())
    if args.lower is None or args.upper is None:
        missing = [n for n in names if n not in DEFAULT_BOX]
        if missing:
            raise RimlessError(f"give --lower and --upper: no default bounds for {', '.join(missing)}")
    lower = number_list(args.lower, "--lower") if args.lower is not None else [DEFAULT_BOX[n][0] for n in names]
    upper = number_list(args.upper, "--upper") if args.upper is not None else [DEFAULT_BOX[n][1] for n in names]
    phi_range = None
    if args.phi_range_deg is not None:
        r = number_list(args.phi_range_deg, "--phi-range-deg", 2, "a,b")
        phi_range = (math.radians(r[0]), math.radians(r[1]))
    if args.max_iter < 1:
        raise RimlessError(f"--max-iter must be >= 1, got {args.max_iter}")
    box = dict(names=names, lower=lower, upper=upper, params=params, max_iter=args.max_iter)
    if args.objective == "impact":
        res = design_for_impact(phi_range=phi_range, **box)
    else:
        res = design_for_cot(args.speed, **box)
    out = res.report()
    if args.json:
        print_json(out)
        return 0
    print(f"Mechanism design, objective '{out['objective']}'")
    for n in names:
        print(f"  {n:>3s}: {out['start'][n]:.6f} -> {out['optimum'][n]:.6f}")
    print(f"  objective: {out['value_before']:.8e} -> {out['value_after']:.8e} "
          f"(best of the {5}^n check grid: {out['grid_best']:.8e})")
    print(f"  iterations {out['iterations']}, projected-gradient norm {out['projected_gradient']:.2e}, "
          f"perturbation check {'passed' if out['perturbation_ok'] else 'FAILED'}; verified: {out['verified']}")
    if args.objective == "cot":
        print(f"  gait: phi = {math.degrees(out['phi']):.4f} deg, speed {out['speed']:.6f} m/s, "
              f"theta_dot* = {out['theta_dot']:.6f} rad/s")
    else:
        print(f"  worst case over the phi range: {out['worst_case']:.8e}")
    return 0
