"""``cycle`` subcommand: the reduced-model gait (limit cycle) for a torso angle and slope.

JSON keys: ``theta_dot`` [rad/s at θ = 0], ``multiplier`` (real: the reduced map is 1-D), ``period`` [s],
``speed`` [m/s], ``phi``, ``slope`` [rad], ``step_length`` [m], ``energy_lost_per_impact`` [J],
``phi_min`` [rad], ``newton_iterations``, ``residual``.

``energy_lost_per_impact`` = K⁻ − K⁺ can be negative: the locked-torso impact (eq. 4b) keeps
φ̇ = 0 with an impulsive motor torque whose work is included; to first order in α,
ξ_r − 1 ∝ 2 α l1 (m2 l2 sin φ − m_t l1 α), so with many spokes (Table 1 at φ = 18.26°: n ≥ 81)
the motor adds more than the collision dissipates (tests/test_boundary.py).
"""

from __future__ import annotations

import argparse
import math

from rimless_jax.cli.common import (
    add_json_argument,
    add_set_argument,
    add_slope_argument,
    finite_float,
    print_json,
    print_rows,
    wheel_params,
)
from rimless_jax.model import paper

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``cycle`` subcommand."""
    p = subparsers.add_parser("cycle", help="the reduced-model gait (limit cycle) for a torso angle and slope")
    p.add_argument("--phi-deg", type=finite_float, default=paper.PHI0_DEG,
                   help=f"torso angle [deg] (default {paper.PHI0_DEG})")
    add_slope_argument(p)
    add_set_argument(p)
    p.add_argument("--allow-outside", action="store_true", help="allow phi outside (slope, pi/2 + slope)")
    add_json_argument(p)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Find the limit cycle; print a table or JSON; return the exit status."""
    from rimless_jax.poincare import find_gait, find_walking_boundary

    params = wheel_params(args)
    phi = math.radians(args.phi_deg)
    cyc = find_gait(phi, params, allow_outside=args.allow_outside)
    mult = complex(cyc.multipliers[0])
    out = {
        "theta_dot": float(cyc.theta_dot),
        "multiplier": mult.real,  # always real: the reduced section map is 1-D
        "period": float(cyc.period),
        "speed": float(cyc.speed),
        "phi": phi,
        "slope": float(params.slope),
        "step_length": float(cyc.step_length),
        "energy_lost_per_impact": float(cyc.energy_lost),
        "phi_min": find_walking_boundary(params),
        "newton_iterations": int(cyc.iterations),
        "residual": float(cyc.residual),
    }
    if args.json:
        print_json(out)
        return 0
    rows = [
        ("torso angle phi", f"{phi:.6f} rad ({args.phi_deg:.4f} deg)"),
        ("slope gamma", f"{out['slope']:.6f} rad ({math.degrees(out['slope']):.4f} deg)"),
        ("theta_dot* at theta = 0", f"{out['theta_dot']:.10f} rad/s"),
        ("Floquet multiplier", f"{mult.real:.10f}"),
        ("step period", f"{out['period']:.10f} s"),
        ("average hip speed", f"{out['speed']:.10f} m/s"),
        ("step length", f"{out['step_length']:.6f} m"),
        ("energy lost per impact", f"{out['energy_lost_per_impact']:.6e} J"),
        ("walking boundary phi_min", f"{out['phi_min']:.6f} rad ({math.degrees(out['phi_min']):.4f} deg)"),
        ("Newton iterations / residual", f"{out['newton_iterations']} / {out['residual']:.2e}"),
    ]
    print_rows("Reduced-model gait (rimless wheel with torso)", rows)
    return 0
