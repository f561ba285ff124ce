"""``tune`` subcommand: ``rimless-jax tune --controller dt|ct [--objective roa|mfpt] [--sigma-deg S]
[--steps N] [--iterations N] [--json]``.

Tunes the DT gain K or the CT gain k(θ) (its first Chebyshev coefficients) by gradient ascent
(optax Adam) on a smooth surrogate, starting from the paper's LQR design, and checks the result
by the exact measure (:mod:`rimless_jax.analysis.controller_tuning`): objective ``roa`` (default)
the upper end y_hi of the recovered interval of y = θ̇ − θ̇* at θ = 0; objective ``mfpt`` the mean first passage time on terrain with slopes N(γ, σ²): DT by the
Markov chain, CT by Monte Carlo walkers (the CT chain integrates every mesh transition).
JSON keys (``TuningResult.report``): ``controller``, ``objective``, ``parameter_names``,
``parameters_before``/``_after`` [s], ``surrogate_before``/``_after``, ``measure_before``/``_after``
and ``measure_resolution`` [rad/s], ``better``, ``verdict``, ``interval_before``/``_after``,
``open_ends_before``/``_after``, ``multiplier_before``/``_after``, ``iterations``,
``surrogate_history``, ``parameter_history``, ``settings``, ``seconds``.
"""

from __future__ import annotations

import argparse
import math

from rimless_jax.cli.common import (
    add_json_argument,
    add_set_argument,
    add_slope_argument,
    finite_float,
    positive_float,
    print_json,
    print_rows,
    wheel_params,
)
from rimless_jax.model import paper

__all__ = ["register", "run"]

_DEFAULTS_HELP = "default {dt} for dt, {ct} for ct: the API's (tune_dt, tune_ct)"


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``tune`` subcommand."""
    p = subparsers.add_parser(
        "tune", help="tune the DT gain K or the CT gain k(theta) by gradient for a wider region of attraction",
        description="Gradient ascent (optax Adam) on a smooth surrogate of the recovered interval at theta = 0 "
                    "from the LQR design, verified by the exact measure (the recovered interval's upper end).",
    )
    p.add_argument("--controller", choices=("dt", "ct"), required=True,
                   help="dt: the gain K (closed-form steps); ct: k(theta)'s first Chebyshev coefficients "
                        "(integrated steps: compiles for about a minute)")
    p.add_argument("--objective", choices=("roa", "mfpt"), default="roa",
                   help="roa (default): the recovered interval's upper end at theta = 0; mfpt: the mean first "
                        "passage time on rough terrain at --sigma-deg (dt: Markov chain; ct: Monte Carlo)")
    p.add_argument("--sigma-deg", type=positive_float, default=None, metavar="S",
                   help="mfpt: the slopes' standard deviation [deg] (default 1 for dt, 3 for ct)")
    p.add_argument("--unconstrained", action="store_true",
                   help="mfpt: let K leave the gains that keep the nominal cycle stable (|A + B K| <= 0.95); "
                        "a destabilising gain may walk longer on another, faster gait at the torso clip")
    p.add_argument("--steps", type=int, default=None, metavar="N",
                   help="steps per run (default 25 for roa; per surrogate walker for mfpt: 300 dt, 150 ct)")
    p.add_argument("--iterations", type=int, default=None, metavar="N",
                   help="Adam iterations (" + _DEFAULTS_HELP.format(dt="40 (30 for mfpt)", ct=15) + ")")
    p.add_argument("--learning-rate", type=positive_float, default=None, metavar="LR",
                   help="Adam's step size [s] (" + _DEFAULTS_HELP.format(dt=0.03, ct=0.05) + ")")
    p.add_argument("--phi-deg", type=finite_float, default=None,
                   help=f"the nominal torso angle phi0 [deg] (default {paper.PHI0_DEG})")
    add_slope_argument(p)
    add_set_argument(p)
    add_json_argument(p)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Tune the controller; print a table or JSON; return the exit status."""
    from rimless_jax.analysis.controller_tuning import CT_MFPT_SIGMA, MFPT_SIGMA, tune_ct, tune_ct_mfpt, tune_dt, tune_dt_mfpt
    from rimless_jax.errors import RimlessError

    if (args.sigma_deg is not None or args.unconstrained) and args.objective != "mfpt":
        raise RimlessError("--sigma-deg and --unconstrained belong to --objective mfpt")
    if args.unconstrained and args.controller != "dt":
        raise RimlessError("--unconstrained lifts the DT gain's stability box; the CT coefficients have none")
    params = wheel_params(args)
    phi0 = math.radians(paper.PHI0_DEG if args.phi_deg is None else args.phi_deg)
    given = {k: v for k, v in (("iterations", args.iterations), ("learning_rate", args.learning_rate),
                               ("n_steps", args.steps)) if v is not None}
    if args.objective == "mfpt":
        default = MFPT_SIGMA if args.controller == "dt" else CT_MFPT_SIGMA
        sigma = default if args.sigma_deg is None else math.radians(args.sigma_deg)
        if args.unconstrained:
            given["max_multiplier"] = None
        res = (tune_dt_mfpt if args.controller == "dt" else tune_ct_mfpt)(params, phi0, sigma=sigma, **given)
    else:
        res = (tune_dt if args.controller == "dt" else tune_ct)(params, phi0, **given)
    if args.json:
        unit = res.measure_unit
        print_json(res, units={"measure_before": unit, "measure_after": unit, "measure_resolution": unit})
        return 0
    _print_table(res)
    return 0


def _interval(iv, open_ends) -> str:
    if iv is None:
        return "n/a"
    ends = [f"{v:.6f}{' (grid edge)' if o else ''}" for v, o in zip(iv, open_ends)]
    return f"[{ends[0]}, {ends[1]}]"


def _print_table(res) -> None:
    names = ", ".join(res.parameter_names)
    fmt = lambda xs: "[" + ", ".join(f"{v:.6f}" for v in xs) + "]"
    if res.objective == "mfpt":
        setting = (f"sigma = {math.degrees(res.settings['sigma']):g} deg, {res.settings['n_walkers']} walkers "
                   f"of N = {res.settings['n_steps']} steps")
        exact = "exact MFPT (" + ("Markov chain" if res.controller == "dt" else
                                  f"{res.settings['measure_walkers']} Monte Carlo walkers") + ")"
    else:
        setting = f"N = {res.settings['n_steps']} steps, conv_tol = {res.settings['conv_tol']:g} rad/s"
        exact = "exact y_hi"
    rows = [
        (f"parameters ({names}) [s]", f"{fmt(res.parameters_before)} (LQR) -> {fmt(res.parameters_after)} (tuned)"),
        ("surrogate S", f"{res.surrogate_before:.6f} -> {res.surrogate_after:.6f} ({res.iterations} Adam iterations)"),
        (f"{exact} [{res.measure_unit}]", f"{res.measure_before:.6f} -> {res.measure_after:.6f} "
                                             f"(resolution {res.measure_resolution:.1e}): {res.verdict.upper()}"),
        ("recovered interval [rad/s]", f"{_interval(res.interval_before, res.open_ends_before)} -> "
                                       f"{_interval(res.interval_after, res.open_ends_after)}"),
        ("local closed-loop multiplier", f"{res.multiplier_before:.6f} -> {res.multiplier_after:.6f}"),
        ("wall time [s]", f"{res.seconds:.1f}"),
    ]
    if res.objective == "mfpt":
        rows = [r for r in rows if not r[0].startswith("recovered interval")]
    print_rows(f"Tuned {res.controller.upper()} controller: objective {res.objective} ({setting})", rows)
