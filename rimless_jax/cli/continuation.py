"""``continuation`` subcommand: ``rimless-jax continuation --param NAME --from A --to B
[--controller none|dt] [--model reduced|full] [--phi-deg P] [--orbit] [--no-switch] [--json] [--plot FILE]``.

Continues the reduced-model gait in NAME (``phi``, a ``WheelParams`` field, or ``K`` for the DT
gain with ``--controller dt``) by pseudo-arclength continuation
(:func:`rimless_jax.continuation.gait_problem`) — or, ``--model full`` (implied by ``kp``/``kd``), the
full model under PFL in ``phi``, a ``WheelParams`` field or a PFL gain
(:func:`rimless_jax.continuation.continue_full_gait`) — continues the period-2 branch born at every
period doubling and both halves of the branch crossing at every branch point (unless
``--no-switch``), and with ``--orbit`` iterates the map over a grid of the range (the orbit diagram). JSON keys (``Branch.report``): ``param``, ``period_steps`` (1),
``branch`` (list of {``value``, ``theta_dot``, ``multipliers`` as [re, im] pairs, ``stable``,
``newton_iterations``, ``noise_floor``}), ``bifurcations`` (list of {``type`` in
fold|branch_point|period_doubling|neimark_sacker|walking_boundary, ``value``, ``theta_dot``}),
``end`` (why the branch ended), ``period2_branches`` (the same for each period-2 branch, rows
with ``orbit_theta_dot``: θ̇ at both points of the 2-cycle), ``period2_failures`` ({``value``,
``error``} of a period doubling where no period-2 branch was found), ``crossing_branches`` (the
same for each half of a branch switched onto at a branch point, with ``side``: +1 towards larger
λ, −1 towards smaller; at a pitchfork, whose crossing branch has no λ part, towards growing and
falling θ̇), ``crossing_failures`` ({``value``, ``side``, ``error``}) and, with ``--orbit``,
``orbit_diagram`` ({``value``: the grid, ``theta_dot``: kept iterates per value and initial
condition, null for a run that stopped walking, ``status``: each run's status name}).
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

ORBIT_VALUES = 200
"""λ values of the ``--orbit`` grid."""
ORBIT_TRANSIENT, ORBIT_KEEP = 500, 48
"""Steps discarded, then kept, per run of the orbit diagram (4 initial conditions per value)."""


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``continuation`` subcommand."""
    p = subparsers.add_parser(
        "continuation", help="continue the reduced-model gait in a parameter: multipliers, stability, bifurcations",
        description="Pseudo-arclength continuation of the reduced-model limit cycle (closed-form map by default), "
                    "with the period-2 branch at every period doubling and an optional orbit diagram.",
    )
    p.add_argument("--param", required=True, metavar="NAME",
                   help="phi, a wheel parameter (slope, l1, l2, m1, m2, I1, I2, g), K (the DT gain, --controller dt), "
                        "or kp / kd: a PFL gain of the FULL model (eq. 11) tracking phi0 (--controller none) or the "
                        "DT law (--controller dt), the other gain at 100 1/s^2 / 20 1/s; theta engine, no period-2 "
                        "switching or orbit diagram")
    p.add_argument("--from", dest="start", type=float, required=True, metavar="A",
                   help="start of the range, in the parameter's unit (rad for phi and slope, s for K)")
    p.add_argument("--to", dest="stop", type=float, required=True, metavar="B", help="end of the range")
    p.add_argument("--controller", choices=("none", "dt"), default="none",
                   help="none: constant torso angle; dt: the DT law in the gain K (default none)")
    p.add_argument("--phi-deg", type=finite_float, default=None,
                   help=f"constant torso angle, or the DT design's phi0 [deg] (default {paper.PHI0_DEG}); "
                        "not with --param phi (the range is the torso angle)")
    p.add_argument("--model", choices=("reduced", "full"), default="reduced",
                   help="reduced (default); full: the full model (eq. 1) under PFL (eq. 11, k_p = 100 1/s^2, "
                        "k_d = 20 1/s) tracking phi0 (--controller none) or the DT law, on the theta engine; "
                        "--param phi (constant reference), a wheel parameter, kp or kd (which imply it)")
    p.add_argument("--integrated", action="store_true", help="integrate the swing instead of the closed-form map")
    p.add_argument("--max-points", type=int, default=500, metavar="N", help="most points on the branch (default 500)")
    p.add_argument("--no-switch", action="store_true",
                   help="do not switch branches: no period-2 branch at period doublings, no crossing branch "
                        "at branch points (reduced model; kp/kd never switch)")
    p.add_argument("--orbit", action="store_true",
                   help=f"orbit diagram: iterate the map at {ORBIT_VALUES} values of the range from 4 starts near "
                        f"the branch ({ORBIT_TRANSIENT} steps discarded, {ORBIT_KEEP} kept); in --plot and --json")
    add_slope_argument(p)
    add_set_argument(p, "override a parameter (see `cycle`)")
    p.add_argument("--plot", type=str, default=None, metavar="FILE", help="save the bifurcation diagram PNG")
    add_json_argument(p)
    p.set_defaults(func=run)
    return p


PARAMETER_UNITS = {"phi": "rad", "K": "s", "kp": "1/s^2", "kd": "1/s", "slope": "rad", "l1": "m", "l2": "m", "m1": "kg", "m2": "kg",
                   "I1": "kg m^2", "I2": "kg m^2", "g": "m/s^2"}
"""The unit of the continuation parameter λ (the JSON's ``value``)."""


def run(args: argparse.Namespace) -> int:
    """Continue the branches; print a table or JSON (and save the plot); return the exit status."""
    from rimless_jax.continuation import BifurcationType, dt_gain_crossings, gait_problem
    from rimless_jax.errors import RimlessError

    if args.plot is not None:  # before the work: an unwritable path must not lose it
        from rimless_jax.experiments.io import check_figure_path

        check_figure_path(args.plot, "--plot")
    params = wheel_params(args)
    phi = None if args.param == "phi" and args.phi_deg is None else math.radians(
        paper.PHI0_DEG if args.phi_deg is None else args.phi_deg)
    if args.param in ("kp", "kd") or args.model == "full":
        return _run_pfl(args, params, phi)
    problem = gait_problem(args.param, args.start, args.stop, params=params, phi=phi, controller=args.controller,
                           integrated=args.integrated)
    branch = problem.branch(max_points=args.max_points)
    period2, failures = [], []
    for b in (() if args.no_switch else branch.bifurcations):
        if b.type == BifurcationType.PERIOD_DOUBLING:
            try:
                period2.append(problem.period_two(b, max_points=args.max_points))
            except RimlessError as e:  # the primary branch stands; the failure is reported
                failures.append({"value": b.value, "error": str(e)})
                note(f"no period-2 branch at {args.param} = {b.value:.10f}: {e}")
    crossing, crossing_failures = _crossings(args, problem, branch)
    orbit = problem.orbit_diagram(branch, ORBIT_VALUES, n_transient=ORBIT_TRANSIENT, n_keep=ORBIT_KEEP) \
        if args.orbit else None
    if args.plot is not None:
        from rimless_jax.plotting import save_bifurcation_diagram

        save_bifurcation_diagram(args.plot, branch, period2=period2, orbit=orbit, crossing=[b for _, b in crossing])
        note(f"wrote {args.plot}")
    if args.json:
        out = {**branch.report(), "period2_branches": [b.report() for b in period2], "period2_failures": failures,
               "crossing_branches": [{**b.report(), "side": side} for side, b in crossing],
               "crossing_failures": crossing_failures}
        units = {"value": PARAMETER_UNITS.get(args.param, "?"), "period_steps": "count"}
        if period2:
            units["orbit_theta_dot"] = "rad/s"
        if crossing or crossing_failures:
            units["side"] = "1"  # +1 or -1: which half of the crossing branch
        if orbit is not None:
            out["orbit_diagram"] = _orbit_json(orbit)
        print_json(out, units=units)
        return 0
    _print_table(args, branch, period2, failures, orbit)
    for side, b in crossing:
        _print_branch(f"Crossing branch from the branch point, side {side:+d} (+1: towards larger {args.param}, "
                      "or growing theta_dot at a pitchfork", args.param, b)
    for f in crossing_failures:
        print(f"No crossing branch (side {f['side']:+d}) at {args.param} = {f['value']:.10f}: {f['error']}")
    if args.controller == "dt":
        c = dt_gain_crossings(phi, params)
        print(f"Linearised loop A + B K (A = {c.A:.6f}, B = {c.B:.6f}; autodiff of the closed-form map): "
              f"+1 at K = {c.K_plus:.10f}, -1 at K = {c.K_minus:.10f}")
    return 0


def _run_pfl(args, params, phi0) -> int:
    """The full model under PFL, continued in a gain, a wheel field or φ0 (``continuation.continue_full_gait``)."""
    from rimless_jax.continuation import continue_full_gait
    from rimless_jax.errors import RimlessError

    if args.orbit or args.integrated:
        raise RimlessError(f"--param {args.param} --model full continues the full model on the theta engine: "
                           "--orbit and --integrated are for the reduced model")
    if args.param == "K":
        raise RimlessError("--model full continues kp, kd, phi or a wheel parameter; the DT gain K is a "
                           "reduced-model parameter (--model reduced --controller dt)")
    branch = continue_full_gait(args.param, args.start, args.stop, params=params, phi0=phi0,
                                controller=args.controller, max_points=args.max_points)
    if args.plot is not None:
        from rimless_jax.plotting import save_bifurcation_diagram

        save_bifurcation_diagram(args.plot, branch)
        note(f"wrote {args.plot}")
    if args.json:
        out = {**branch.report(), "period2_branches": [], "period2_failures": [], "crossing_branches": [],
               "crossing_failures": []}
        print_json(out, units={"value": PARAMETER_UNITS[args.param], "period_steps": "count"})
        return 0
    _print_branch(f"Continuation of the FULL-model gait under PFL in {args.param} from {args.start:g} to "
                  f"{args.stop:g} (reference {args.controller}", args.param, branch)
    return 0


def _crossings(args, problem, branch) -> tuple[list, list]:
    """Both halves of the crossing branch at every branch point (unless ``--no-switch``), and the failures."""
    from rimless_jax.continuation import BifurcationType
    from rimless_jax.errors import RimlessError

    found, failures = [], []
    for b in (() if args.no_switch else branch.bifurcations):
        if b.type != BifurcationType.BRANCH_POINT:
            continue
        for side in (1, -1):
            try:
                found.append((side, problem.crossing(b, side, max_points=args.max_points)))
            except RimlessError as e:  # the primary branch stands; the failure is reported
                failures.append({"value": b.value, "side": side, "error": str(e)})
                note(f"no crossing branch (side {side:+d}) at {args.param} = {b.value:.10f}: {e}")
    return found, failures


def _orbit_json(orbit) -> dict:
    import numpy as np

    from rimless_jax.status import status_name

    walking = np.asarray(orbit.walking)
    thd = np.where(walking[..., None], np.asarray(orbit.iterates).reshape(*walking.shape, -1), np.nan)
    return {"value": np.asarray(orbit.values), "theta_dot": thd,
            "status": [[status_name(s) for s in row] for row in np.asarray(orbit.status)]}


def _print_table(args, branch, period2, failures, orbit) -> None:
    _print_branch(f"Continuation of the reduced-model gait in {args.param} from {args.start:g} to {args.stop:g} "
                  f"(controller {args.controller}", args.param, branch)
    for b in period2:
        print(f"Period-2 branch (fixed points of P∘P) from the period doubling: {len(b.values)} points, ended: {b.end}")
        print(f"  {args.param:>12s}  {'theta_dot (2-cycle)':>27s}  {'max |mu|':>10s}  stable")
        for v, orb, mu, s in zip(b.values, b.orbits, b.multipliers, b.stable):
            pts = "  ".join(f"{b.theta_dot(y):12.8f}" for y in orb)
            print(f"  {v:12.8f}  {pts:>27s}  {max(abs(mu)):10.6f}  {'yes' if s else 'no'}")
        _print_special(args.param, b)
    for f in failures:
        print(f"No period-2 branch at {args.param} = {f['value']:.10f}: {f['error']}")
    if orbit is not None:
        import numpy as np

        w = np.asarray(orbit.walking)
        print(f"Orbit diagram: {w.shape[0]} values x {w.shape[1]} starts, {w.mean():.0%} of the runs walk "
              f"(plotted with --plot, listed with --json)")


def _print_branch(head: str, param: str, branch) -> None:
    """The branch as a table: ``head`` + its size and end, one row per point, then its special points."""
    print(f"{head}, {len(branch.values)} points, ended: {branch.end})")
    print(f"  {param:>12s}  {'theta_dot*':>13s}  {'max |mu|':>10s}  stable")
    for v, y, mu, s in zip(branch.values, branch.section_states, branch.multipliers, branch.stable):
        print(f"  {v:12.6f}  {branch.theta_dot(y):13.8f}  {max(abs(mu)):10.6f}  {'yes' if s else 'no'}")
    _print_special(param, branch)


def _print_special(param: str, branch) -> None:
    print("Special points:" if branch.bifurcations else "Special points: none")
    for b in branch.bifurcations:
        print(f"  {b.type:<17s} {param} = {b.value:.10f}, theta_dot* = {branch.theta_dot(b.section_state):.8f}")
