"""``continuation`` subcommand: ``rimless-jax continuation --param NAME --from A --to B
[--controller none|dt] [--phi-deg P] [--json] [--plot FILE]``.

Continues the reduced-model gait in NAME (``phi``, a ``WheelParams`` field, or ``K`` for the DT
gain with ``--controller dt``) by pseudo-arclength continuation
(:func:`rimless_jax.continuation.continue_gait`). JSON keys (``Branch.report``): ``param``,
``branch`` (list of {``value``, ``theta_dot``, ``multipliers`` as [re, im] pairs, ``stable``}),
``bifurcations`` (list of {``type`` in fold|branch_point|period_doubling|neimark_sacker|
walking_boundary, ``value``, ``theta_dot``}) and ``end`` (why the branch ended).
"""

from __future__ import annotations

import argparse
import math

from rimless_jax.cli.common import (
    add_json_argument,
    add_set_argument,
    add_slope_argument,
    finite_float,
    note,
    print_json,
    wheel_params,
)
from rimless_jax.model import paper

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``continuation`` subcommand."""
    p = subparsers.add_parser(
        "continuation", help="continue the reduced-model gait in a parameter: multipliers, stability, bifurcations",
        description="Pseudo-arclength continuation of the reduced-model limit cycle (closed-form map by default).",
    )
    p.add_argument("--param", required=True, metavar="NAME",
                   help="phi, a wheel parameter (slope, l1, l2, m1, m2, I1, I2, g) or K (the DT gain, --controller dt)")
    p.add_argument("--from", dest="start", type=float, required=True, metavar="A",
                   help="start of the range, in the parameter's unit (rad for phi and slope, s for K)")
    p.add_argument("--to", dest="stop", type=float, required=True, metavar="B", help="end of the range")
    p.add_argument("--controller", choices=("none", "dt"), default="none",
                   help="none: constant torso angle; dt: the DT law in the gain K (default none)")
    p.add_argument("--phi-deg", type=finite_float, default=paper.PHI0_DEG,
                   help=f"constant torso angle, or the DT design's phi0 [deg] (default {paper.PHI0_DEG})")
    p.add_argument("--integrated", action="store_true", help="integrate the swing instead of the closed-form map")
    p.add_argument("--max-points", type=int, default=500, metavar="N", help="most points on the branch (default 500)")
    add_slope_argument(p)
    add_set_argument(p, "override a parameter (see `cycle`)")
    p.add_argument("--plot", type=str, default=None, metavar="FILE", help="save the bifurcation diagram PNG")
    add_json_argument(p)
    p.set_defaults(func=run)
    return p


PARAMETER_UNITS = {"phi": "rad", "K": "s", "slope": "rad", "l1": "m", "l2": "m", "m1": "kg", "m2": "kg",
                   "I1": "kg m^2", "I2": "kg m^2", "g": "m/s^2"}
"""The unit of the continuation parameter λ (the JSON's ``value``)."""


def run(args: argparse.Namespace) -> int:
    """Continue the branch; print a table or JSON (and save the plot); return the exit status."""
    from rimless_jax.continuation import continue_gait, dt_gain_crossings

    if args.plot is not None:  # before the work: an unwritable path must not lose it
        from rimless_jax.experiments.io import check_figure_path

        check_figure_path(args.plot, "--plot")
    params = wheel_params(args)
    phi = math.radians(args.phi_deg)
    branch = continue_gait(args.param, args.start, args.stop, params=params, phi=phi, controller=args.controller,
                           integrated=args.integrated, max_points=args.max_points)
    if args.plot is not None:
        from rimless_jax.plotting import save_bifurcation_diagram

        save_bifurcation_diagram(args.plot, branch)
        note(f"wrote {args.plot}")
    if args.json:
        print_json(branch, units={"value": PARAMETER_UNITS.get(args.param, "?")})
        return 0
    print(f"Continuation of the reduced-model gait in {args.param} from {args.start:g} to {args.stop:g} "
          f"(controller {args.controller}, {len(branch.values)} points, ended: {branch.end})")
    print(f"  {args.param:>12s}  {'theta_dot*':>13s}  {'max |mu|':>10s}  stable")
    for v, y, mu, s in zip(branch.values, branch.section_states, branch.multipliers, branch.stable):
        print(f"  {v:12.6f}  {branch.theta_dot(y):13.8f}  {max(abs(mu)):10.6f}  {'yes' if s else 'no'}")
    print("Special points:" if branch.bifurcations else "Special points: none")
    for b in branch.bifurcations:
        print(f"  {b.type:<17s} {args.param} = {b.value:.10f}, theta_dot* = {branch.theta_dot(b.section_state):.8f}")
    if args.controller == "dt":
        c = dt_gain_crossings(phi, params)
        print(f"Linearised loop A + B K (A = {c.A:.6f}, B = {c.B:.6f}): +1 at K = {c.K_plus:.10f}, "
              f"-1 at K = {c.K_minus:.10f}")
    return 0
