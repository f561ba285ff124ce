"""``optimal-torso`` subcommand: the energy-optimal nominal gait of paper §3.5 (eq. 13).

JSON keys: ``phi_star``, ``phi_min``, ``phi0`` [rad], ``on_boundary``, ``theta_dot`` [rad/s at
θ = 0 on the nominal cycle], ``period`` [s], ``speed`` [m/s], ``energy_lost_per_impact`` [J],
``motor_positive_work`` [J/step], ``cost_of_transport``, ``multiplier``, ``slope`` [rad].
"""

from __future__ import annotations

import argparse
import json
import math

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``optimal-torso`` subcommand."""
    p = subparsers.add_parser(
        "optimal-torso",
        help="energy-optimal nominal torso angle (paper eq. 13, constrained to walking angles)",
        description="Minimise ||I - Xi_2(phi)||_F^2 (eq. 13), raise the lower bound to the walking "
        "boundary phi_min, and report the nominal gait at phi0 with its energetics.",
    )
    p.add_argument("--slope-deg", type=float, default=None, help="ground slope [deg], > 0 downhill (default 0)")
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="override a parameter (l1, l2, m1, m2, I1, I2, g, slope [rad], n_spokes)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)
    return p


def report(params) -> dict:
    """The numbers the subcommand prints (also used by experiments)."""
    from rimless_jax.gait.energetics import step_energetics
    from rimless_jax.gait.torso import nominal_gait

    ng = nominal_gait(params)
    e = step_energetics(ng.cycle.theta_dot, ng.phi0, params)
    mult = complex(ng.cycle.multipliers[0])
    return {
        "phi_star": ng.phi_star,
        "phi_min": ng.phi_min,
        "phi0": ng.phi0,
        "on_boundary": bool(ng.on_boundary),
        "theta_dot": float(ng.cycle.theta_dot),
        "period": float(ng.cycle.period),
        "speed": float(ng.cycle.speed),
        "energy_lost_per_impact": float(ng.cycle.energy_lost),
        "motor_positive_work": float(e.motor_positive_work),
        "cost_of_transport": float(e.cost_of_transport),
        "multiplier": mult.real,
        "slope": float(params.slope),
    }


def run(args: argparse.Namespace) -> int:
    from rimless_jax.cli import _params, print_rows

    out = report(_params(args))
    if args.json:
        print(json.dumps(out))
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
