"""``simulate`` subcommand: the full model (eq. 1) in closed loop with the DT or CT
controller through the PFL torque (eq. 11), from the paper's initial state by default.

JSON keys: the fields of :class:`~rimless_jax.control.closed_loop.ClosedLoopSummary`
(``status``, ``converged``, ``final_theta_dot``, ``steps``, ``motor_work_per_step``, ...),
then the run's settings ``controller``, ``phi0`` [rad], ``slope`` [rad] and ``gain``
(K [s] for dt, k(0) [s] for ct, 0 for none).
"""

from __future__ import annotations

import argparse
import math

from rimless_jax.cli.common import (
    add_json_argument,
    add_set_argument,
    add_slope_argument,
    finite_float,
    nonnegative_float,
    number_list,
    positive_float,
    note,
    print_json,
    print_rows,
    wheel_params,
)
from rimless_jax.errors import RimlessError
from rimless_jax.model import paper

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``simulate`` subcommand."""
    p = subparsers.add_parser(
        "simulate", help="closed-loop full-model walking with the DT or CT torso controller",
        description="Full model + partial feedback linearisation tracking the DT/CT torso reference.",
    )
    p.add_argument("--controller", choices=("ct", "dt", "none"), default="ct",
                   help="ct: transverse LQR, dt: DLQR once per step, none: hold phi0 (default ct)")
    p.add_argument("--steps", type=int, default=20, help="number of steps (default 20)")
    p.add_argument("--x0", type=str, default=None, metavar="TH,PHI,THD,PHID",
                   help="initial state (rad, rad/s); default the paper's (0, pi/2+slope, 1/2, 0)")
    add_slope_argument(p)
    p.add_argument("--phi-deg", type=finite_float, default=paper.PHI0_DEG,
                   help=f"nominal torso angle phi0 [deg] (default {paper.PHI0_DEG}, the paper's, as for cycle, "
                   "roa and reproduce)")
    add_set_argument(p, "override a parameter")
    p.add_argument("--kp", type=nonnegative_float, default=100.0, help="PFL gain k_p >= 0 [1/s^2] (default 100)")
    p.add_argument("--kd", type=nonnegative_float, default=20.0, help="PFL gain k_d >= 0 [1/s] (default 20)")
    p.add_argument("--u-max", type=positive_float, default=None, help="torque saturation > 0 [N m] (default none)")
    p.add_argument("--plot", type=str, default=None, metavar="FILE",
                   help="save a phase portrait (PNG, or another format by the suffix)")
    add_json_argument(p)
    p.set_defaults(func=run)
    return p


def _x0(text, params):
    """``--x0 TH,PHI,THD,PHID``, or the paper's initial state when not given."""
    import jax.numpy as jnp

    from rimless_jax.control.closed_loop import paper_initial_state

    if text is None:
        return paper_initial_state(params)
    vals = number_list(text, "--x0", 4, "TH,PHI,THD,PHID")
    if abs(vals[0]) > params.alpha:
        raise RimlessError(f"--x0: theta must lie in [-alpha, alpha] = +-{params.alpha:.6f} rad, got {vals[0]}")
    return jnp.asarray(vals)


def run(args: argparse.Namespace) -> int:
    """Design the controller, run the closed loop; print a table or JSON; return the exit status."""
    from rimless_jax.control import design_ct, design_dt, nominal_theta_dot0, resolve_phi0
    from rimless_jax.control.closed_loop import full_closed_loop, make_reference, summarize
    from rimless_jax.simulate import rollout

    if args.steps < 1 or args.steps > 1000:
        raise RimlessError(f"--steps must be in 1..1000, got {args.steps}")
    if args.plot is not None:  # before the run: an unwritable path must not lose it
        from rimless_jax.experiments.io import check_figure_path

        check_figure_path(args.plot, "--plot")
    params = wheel_params(args)
    x0 = _x0(args.x0, params)
    phi0 = resolve_phi0(params, math.radians(args.phi_deg))
    thd_star = nominal_theta_dot0(params, phi0)
    dt = ct = None
    if args.controller == "dt":
        dt = design_dt(params, phi0, n_check=0)
        gain = float(dt.K)
    elif args.controller == "ct":
        ct = design_ct(params, phi0)
        gain = float(ct.k_at(0.0))
    else:
        gain = 0.0
    system = full_closed_loop(make_reference(args.controller, phi0, dt=dt, ct=ct), params, kp=args.kp,
                              kd=args.kd, u_max=float("inf") if args.u_max is None else args.u_max)
    result = rollout(system, x0, args.steps)
    out = summarize(result, system, thd_star)
    if args.plot is not None:
        from rimless_jax.plotting import save_phase_portrait

        save_phase_portrait(args.plot, system, result, phi0, thd_star)
        note(f"wrote {args.plot}")
    if args.json:
        print_json({**out.report(), "controller": args.controller, "phi0": phi0, "slope": float(params.slope),
                    "gain": gain})
        return 0
    rows = [
        ("controller", args.controller), ("status", out.status), ("converged", str(out.converged)),
        ("steps completed", str(out.steps)),
        ("phi0", f"{phi0:.6f} rad ({math.degrees(phi0):.4f} deg)"),
        ("nominal theta_dot* at theta = 0", f"{thd_star:.6f} rad/s"),
        ("final theta_dot at theta = 0", "-" if out.final_theta_dot is None else f"{out.final_theta_dot:.6f} rad/s"),
        ("motor work, last step", "-" if out.motor_work_per_step is None else f"{out.motor_work_per_step:.6f} J"),
    ]
    print_rows("Closed-loop full model (PFL torso tracking)", rows)
    return 0
