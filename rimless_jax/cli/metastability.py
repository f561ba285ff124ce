"""``metastability`` subcommand: ``rimless-jax metastability --sigma-deg S [--controller none|dt|ct]
[--method markov|montecarlo|both] [--model reduced|full] [--walkers N] [--json] [--plot FILE]``.

The mean first passage time (MFPT, steps before a fall) on a terrain whose every slope is
i.i.d. N(γ̄, σ²) (:func:`rimless_jax.analysis.metastability.metastability`): a Markov chain on
the (θ̇, slope) mesh and/or direct Monte Carlo. JSON keys (``MetastabilityResult.report``):
``mfpt_steps`` {``markov``, ``markov_eigen`` (1/(1 − λ₂) − 1), ``montecarlo``} [steps],
``lambda2``, ``mesh_size``, ``walkers``, ``stderr`` [steps], ``sigma`` [rad], ``controller``, and
the mesh's refinement, the quasi-stationary distribution (``qsd_theta_dot``, ``qsd_density``),
the walkers' ``censored`` count and ``failures``, ``z_score`` and ``agree`` when both methods ran.
"""

from __future__ import annotations

import argparse
import math

from rimless_jax.cli.common import (
    add_json_argument,
    add_set_argument,
    add_slope_argument,
    finite_float,
    is_quiet,
    note,
    positive_float,
    print_json,
    print_rows,
    wheel_params,
)
from rimless_jax.model import paper

__all__ = ["METHOD_UNITS", "register", "run"]

METHOD_UNITS = {"markov": "steps", "markov_eigen": "steps", "montecarlo": "steps"}
"""Units of the keys inside ``mfpt_steps`` (named by method, so not in ``results.UNITS``)."""


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``metastability`` subcommand."""
    p = subparsers.add_parser(
        "metastability", help="mean first passage time to a fall on random slopes (Markov chain, Monte Carlo)",
        description="Steps walked before a fall when every slope is i.i.d. N(slope, sigma^2): an absorbing Markov "
                    "chain on the (theta_dot, slope) mesh and/or batched Monte Carlo walkers.",
    )
    p.add_argument("--sigma-deg", type=positive_float, required=True, metavar="S",
                   help="standard deviation of the per-step slope [deg], > 0")
    p.add_argument("--controller", choices=("none", "dt", "ct"), default="none",
                   help="none: hold phi0; dt: DLQR once per step; ct: transverse LQR (default none)")
    p.add_argument("--method", choices=("markov", "montecarlo", "both"), default="both", help="(default both)")
    p.add_argument("--model", choices=("reduced", "full"), default="reduced",
                   help="reduced (torso angle = reference) or full (PFL torque, eq. 11; Monte Carlo only) "
                        "(default reduced)")
    p.add_argument("--walkers", type=int, default=100_000, metavar="N",
                   help="Monte Carlo walkers (default 100000; ct and the full model integrate every step: on a CPU "
                        "use a few thousand)")
    p.add_argument("--max-steps", type=int, default=None, metavar="N",
                   help="a walker still walking after N steps is censored (default 20 x the chain's MFPT, "
                        "at least 1000; 10000 without the chain)")
    p.add_argument("--seed", type=int, default=0, help="seed of the walkers' slopes (default 0)")
    p.add_argument("--lanes", type=int, default=None, metavar="N",
                   help="walkers run side by side, each lane walking its share in turn (default walkers/16, "
                        "at most 4096; more suit a GPU); the result does not depend on it")
    p.add_argument("--n-theta-dot", type=int, default=100, metavar="N",
                   help="theta_dot nodes of the coarsest mesh (default 100)")
    p.add_argument("--levels", type=int, default=None, metavar="N",
                   help="most mesh levels (default 5 for none/dt, 4 where every transition is integrated: ct, "
                        "--integrated)")
    p.add_argument("--integrated", action="store_true",
                   help="integrate the reduced model for none/dt too (default: their closed form)")
    p.add_argument("--phi-deg", type=finite_float, default=paper.PHI0_DEG,
                   help=f"nominal torso angle phi0 [deg] (default {paper.PHI0_DEG})")
    add_slope_argument(p, "mean slope [deg], > 0 downhill (default 0)")
    add_set_argument(p, "override a parameter (see `cycle`)")
    p.add_argument("--plot", type=str, default=None, metavar="FILE", help="save the quasi-stationary distribution")
    add_json_argument(p)
    p.set_defaults(func=run)
    return p


def _fmt(v, unit: str = "") -> str:
    return "-" if v is None else f"{v:.6g}{(' ' + unit) if unit else ''}"


def run(args: argparse.Namespace) -> int:
    """Compute the MFPT; print a table or JSON (and save the plot); return the exit status."""
    from rimless_jax.analysis.metastability import metastability

    if args.plot is not None:  # before the work: an unwritable path must not lose it
        from rimless_jax.experiments.io import check_figure_path

        check_figure_path(args.plot, "--plot")
    params = wheel_params(args)
    res = metastability(math.radians(args.sigma_deg), params=params, controller=args.controller,
                        phi0=math.radians(args.phi_deg), method=args.method, model=args.model,
                        integrated=args.integrated, n_theta_dot=args.n_theta_dot, max_levels=args.levels,
                        walkers=args.walkers, max_steps=args.max_steps, seed=args.seed, lanes=args.lanes,
                        progress=False if (args.json or is_quiet()) else None)
    if args.plot is not None:
        from rimless_jax.plotting import save_qsd_plot

        save_qsd_plot(args.plot, res)
        note(f"wrote {args.plot}")
    if args.json:
        print_json(res, units=METHOD_UNITS)
        return 0
    out = res.report()
    rows = [("controller / model / engine", f"{res.controller} / {res.model} / {res.engine}"),
            ("slope sigma", f"{res.sigma:.6g} rad ({args.sigma_deg:g} deg), mean {res.mean_slope:.6g} rad"),
            ("phi0, start theta_dot*", f"{res.phi0:.6f} rad, {res.theta_dot_star:.6f} rad/s")]
    m, c = res.markov, res.montecarlo
    if m is not None:
        rows += [("MFPT, Markov chain (from the start)", _fmt(m.mfpt_steps, "steps")),
                 ("MFPT from the QSD, 1/(1 - lambda2) - 1", _fmt(m.mfpt_eigen_steps, "steps")),
                 ("lambda2", f"{m.lambda2:.10f}"),
                 ("mesh", f"{m.n_theta_dot} theta_dot x {m.n_slopes} slopes = {m.mesh_size} states, "
                          "refinement changes " + ", ".join(f"{100 * c:.3g} %" for c in m.mesh_changes)
                          + f" ({'converged' if m.converged else 'NOT converged'})"),
                 ("probability of leaving the mesh", f"{m.exit_probability:.3g}")]
    if c is not None:
        fails = ", ".join(f"{n} {k}" for k, n in c.failures)
        rows += [("MFPT, Monte Carlo", f"{c.mfpt_steps:.6g} +- {c.stderr:.3g} steps (s.e.)"),
                 ("walkers", f"{c.walkers} (max {c.max_steps} steps, {c.censored} censored; ended: {fails})")]
    if m is not None and c is not None:
        z = out["z_score"]
        rows.append(("Monte Carlo - Markov", "not compared (censored walkers)" if z is None else
                     f"{z:+.2f} standard errors ({'agree' if out['agree'] else 'DISAGREE'})"))
    rows.append(("time", f"{res.seconds:.1f} s"))
    print_rows("Metastable walking on i.i.d. Gaussian slopes", rows)
    return 0
