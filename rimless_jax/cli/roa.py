"""``roa`` subcommand: ``rimless-jax roa [--controller dt|ct|both] [--sections N] [--samples N] [--json]``.

A thin caller of :func:`rimless_jax.analysis.study.study`; ``--json`` prints its
:class:`~rimless_jax.analysis.study.StudySummary` (see there for the keys). The ``dt`` entry
holds, beside ``theta`` and ``empirical``, the validated interval ``certified`` (one ``[lo, hi]``
of y = θ̇ − θ̇*(θ) per θ; ``lo`` null: unbounded), ``sound`` (per θ, against the exact ROA
``exact``), ``K`` [s], ``phi0`` [rad], ``clip`` ([lo, hi] rad) and ``theta_dot_star``.

``--full`` adds a ``full`` object: per controller, the full model's empirical 3-D region of
attraction under PFL (``analysis.full_roa``: ``--full-samples`` uniform samples of (φ, θ̇, φ̇) at
θ = 0 in a box around the full loop's cycle) with ``empirical_volume``, ``volume_fraction``,
``box``, ``n_samples``, ``fixed_point``, ``seconds``, and the proven ellipsoid of
``analysis.validated_full`` for the DT reference (``certified_volume``, ``certified_rho``,
``certified_shape``, ``certified_center``, ``certified_contraction``, ``certified_half_widths``,
``certified_fraction_of_empirical``, ``certified_sound``: every sample inside it recovered,
``certified_samples_inside``); for CT ``certified_volume`` is null with ``certified_reason``.
The other keys are unchanged.
"""

from __future__ import annotations

import argparse
import math
import sys

from rimless_jax.cli.common import (
    add_json_argument,
    add_set_argument,
    add_slope_argument,
    finite_float,
    is_quiet,
    print_json,
    wheel_params,
)
from rimless_jax.errors import RimlessError
from rimless_jax.model import paper
from rimless_jax.results import to_jsonable

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``roa`` subcommand."""
    p = subparsers.add_parser(
        "roa",
        help="regions of attraction of the DT/CT controllers: SOS bounds and empirical maps (Fig. 4)",
        description="SOS estimates (cvxpy + Clarabel) and empirical ROA from batched closed-loop runs.",
    )
    p.add_argument("--controller", choices=("dt", "ct", "both"), default="both")
    p.add_argument("--sections", type=int, default=9, metavar="N", help="CT sections in [-alpha, alpha] (default 9)")
    p.add_argument("--samples", type=int, default=41, metavar="N", help="grid points of y per section (default 41)")
    p.add_argument("--steps", type=int, default=25, metavar="N", help="steps per run (default 25)")
    p.add_argument("--phi-deg", type=finite_float, default=None,
                   help=f"nominal torso angle phi0 [deg] (default {paper.PHI0_DEG})")
    p.add_argument("--full", action="store_true",
                   help="also the full model's empirical 3-D ROA under PFL (DT/CT reference) and, for DT, a proven ellipsoid inside it: a 'full' JSON entry")
    p.add_argument("--full-samples", type=int, default=100_000, metavar="N",
                   help="samples of the full model's 3-D ROA (default 100000; with --full)")
    p.add_argument("--certify-ct", action="store_true",
                   help="also prove the CT loop's interval at theta = 0 by ball arithmetic (~65 s): "
                        "'certified'/'sound' in the ct entry, epsilon_roa_certified")
    add_slope_argument(p)
    add_set_argument(p, "override a parameter (see `cycle`)")
    add_json_argument(p)
    # --full's 1e5-sample study: every core a JAX device, sharded (compilation_cache.prefer_host_devices)
    p.set_defaults(func=run, host_devices=lambda a: a.full)
    return p


def run(args: argparse.Namespace) -> int:
    """Run the ROA study; print a table or JSON; return the exit status."""
    from rimless_jax.analysis.study import check_study_sizes, study

    check_study_sizes(args.sections, args.samples, args.steps)
    if args.full and args.full_samples < 1:
        raise RimlessError(f"--full-samples must be >= 1, got {args.full_samples}")
    params = wheel_params(args)
    ctrl = ("dt", "ct") if args.controller == "both" else (args.controller,)
    phi0 = math.radians(args.phi_deg) if args.phi_deg is not None else None
    progress = False if (args.json or is_quiet()) else None
    raw = study(params, phi0, controllers=ctrl, n_sections=args.sections, n_samples=args.samples,
                n_steps=args.steps, ct_certificate=args.certify_ct, progress=progress)
    out = raw.summary
    full = None
    if args.full:
        from rimless_jax.analysis.full_roa import full_loop, full_model_roa

        full = {}
        for c in ctrl:
            loop = full_loop(params, out.phi0, c, design=raw.designs[c])
            full[c] = full_model_roa(params, out.phi0, c, n_samples=args.full_samples, loop=loop,
                                     progress=progress, certify=True).report()
    if args.json:
        print_json(out if full is None else {**to_jsonable(out), "full": full})
        return 0
    print(f"Regions of attraction (phi0 = {math.degrees(out.phi0):.3f} deg, slope {out.slope:.4f} rad), "
          f"intervals of y = theta_dot - theta_dot*(theta) [rad/s]")
    fmt = lambda iv: "[" + ", ".join(("-inf", "inf")[i] if v is None else f"{v:+.4f}" for i, v in enumerate(iv)) + "]"
    if out.dt is not None:
        d = out.dt
        grid_end = " (grid end)" if d.exact_open_ends[0][0] else ""
        frac = d.certified_fraction_of_true_upper[0]
        print(f"DT  certified (proven, ball arithmetic) {fmt(d.certified[0])}, sound against the exact ROA "
              f"{fmt(d.exact[0])}{grid_end}: {d.sound[0]}; upper end "
              f"{(frac if frac is not None else float('nan')):.9f} of the exact one"
              + (f"; rest state y = {d.certified_excluded[0][0]:+.4f} excluded" if d.certified_excluded[0] else ""))
    if out.ct is not None and out.ct.certified is not None:
        c = out.ct
        i0 = c.theta.index(0.0)
        frac = c.certified_fraction_of_empirical_upper[i0]
        print(f"CT  certified (proven, ball arithmetic) at theta = 0 {fmt(c.certified[i0])}, sound against the "
              f"empirical {fmt(c.empirical[i0])}: {c.sound[i0]}; upper end "
              f"{(frac if frac is not None else float('nan')):.4f} of the empirical one (roll-back edge "
              f"{c.certified_rollback_edge[0]:+.4f})")
        others = [f"{t:+.4f}: {fmt(c.certified[i])}" for i, t in enumerate(c.theta)
                  if i != i0 and c.certified[i][0] is not None]
        if others:
            print("CT  certified at the other sections (starts proven to reach the theta = 0 interval): "
                  + "; ".join(others) + f"; sound: {all(c.sound[i] for i in range(len(c.theta)) if i != i0 and c.certified[i][0] is not None)}")
    for key, r in (("dt", out.dt), ("ct", out.ct)):
        if r is None:
            continue
        sound = r.sos_sound
        print(f"{key.upper()}  SOS{' (not certified)' if key == 'dt' else ''}  (sound: {sound})")
        print(f"  {'theta':>8s}  {'SOS':>20s}  {'empirical':>20s}  {'SOS/emp':>7s}  status")
        for i, th in enumerate(r.theta):
            c = r.conservativeness[i]
            print(f"  {th:+8.4f}  {fmt(r.sos[i]):>20s}  {fmt(r.empirical[i]):>20s}  "
                  f"{(c if c is not None else float('nan')):7.3f}  {r.sos_status[i]}")
    if out.epsilon_roa is not None:
        print(f"epsilon_ROA (CT - DT, SOS, theta = 0) = {out.epsilon_roa:.4f} rad/s   "
              f"(paper: {paper.EPSILON_ROA})")
    if out.epsilon_roa_certified is not None:
        print(f"epsilon_ROA (CT - DT, certified intervals, theta = 0) = {out.epsilon_roa_certified:.4f} rad/s")
    for w in out.warnings:
        print(f"WARNING: {w}", file=sys.stderr)
    for c, r in (full or {}).items():
        print(f"{c.upper()}  full model + PFL, empirical 3-D ROA of (phi, theta_dot, phi_dot) at theta = 0: "
              f"{r['volume_fraction']:.4f} of the box ({r['n_samples']} samples), volume "
              f"{r['empirical_volume']:.4f} +- {r['empirical_volume_standard_error']:.4f} rad (rad/s)^2; "
              + (f"certified: none ({r['certified_reason'].split(':')[0]})" if r["certified_volume"] is None else
                 f"certified (proven ellipsoid, ball arithmetic): volume {r['certified_volume']:.3e} = "
                 f"{r['certified_fraction_of_empirical'] or float('nan'):.2e} of the empirical one, half-widths "
                 f"{', '.join(f'{v:.4f}' for v in r['certified_half_widths'])}, sound against the "
                 f"{r['certified_samples_inside']} samples inside: {r['certified_sound']}"))
    print(f"total {out.seconds:.1f} s")
    return 0
