"""``optimal-torso`` subcommand: the energy-optimal nominal gait of paper §3.5 (eq. 13).

JSON keys: ``phi_star``, ``phi_min``, ``phi0`` [rad], ``on_boundary``, ``theta_dot`` [rad/s at
θ = 0 on the nominal cycle], ``period`` [s], ``speed`` [m/s], ``energy_lost_per_impact`` [J],
``motor_positive_work`` [J/step], ``cost_of_transport``, ``multiplier``, ``slope`` [rad]
(:class:`~rimless_jax.gait.summary.NominalGaitSummary`).
"""

from __future__ import annotations

import argparse
import math

from rimless_jax.cli.common import (
    add_json_argument,
    add_set_argument,
    add_slope_argument,
    print_json,
    print_rows,
    wheel_params,
)

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``optimal-torso`` subcommand."""
    p = subparsers.add_parser(
        "optimal-torso",
        help="energy-optimal nominal torso angle (paper eq. 13, constrained to walking angles)",
        description="Minimise ||I - Xi_2(phi)||_F^2 (eq. 13), raise the lower bound to the walking "
        "boundary phi_min, and report the nominal gait at phi0 with its energetics.",
    )
    add_slope_argument(p)
    add_set_argument(p)
    add_json_argument(p)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Compute the nominal gait; print a table or JSON; return the exit status."""
    from rimless_jax.gait.summary import nominal_gait_summary

    out = nominal_gait_summary(wheel_params(args)).report()
    if args.json:
        print_json(out)
        return 0
    deg = lambda r: f"{r:.8f} rad ({math.degrees(r):.5f} deg)"
    rows = [
        ("slope gamma", deg(out["slope"])),
        ("eq. 13 minimiser phi*", deg(out["phi_star"])),
        ("walking boundary phi_min", deg(out["phi_min"])),
        ("nominal torso angle phi0", deg(out["phi0"]) + ("  [on the stall boundary]" if out["on_boundary"] else "")),
        ("theta_dot* at theta = 0", f"{out['theta_dot']:.8f} rad/s"),
        ("step period / hip speed", f"{out['period']:.6f} s / {out['speed']:.6f} m/s"),
        ("energy lost per impact", f"{out['energy_lost_per_impact']:.6e} J"),
        ("motor positive work/step", f"{out['motor_positive_work']:.6e} J"),
        ("cost of transport", f"{out['cost_of_transport']:.6e}"),
        ("Floquet multiplier", f"{out['multiplier']:.8f}"),
    ]
    print_rows("Energy-optimal nominal gait (paper §3.5, eq. 13)", rows)
    return 0
