"""Command line: ``rimless-jax <command>``.

Every command prints a human-readable table by default and one JSON object with
``--json``. Bad input raises :class:`RimlessError` inside the library; here it becomes a
one-line message on stderr and exit status 2, with no traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from rimless_jax.errors import RimlessError

PHI_PAPER_DEG = 18.26
"""The paper's nominal torso angle φ0 (§4.2)."""


def _parse_sets(items: list[str]):
    """``--set NAME=VALUE`` → {NAME: float or int} (n_spokes is an int)."""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise RimlessError(f"--set expects NAME=VALUE, got {item!r}")
        name, value = item.split("=", 1)
        name = name.strip()
        try:
            out[name] = int(value) if name == "n_spokes" else float(value)
        except ValueError:
            raise RimlessError(f"--set {name}: {value!r} is not a number") from None
    return out


def _params(args):
    from rimless_jax.model import WheelParams, with_fields

    changes = _parse_sets(args.set)
    if args.slope_deg is not None:
        if "slope" in changes:
            raise RimlessError("give the slope once: either --slope-deg or --set slope=")
        changes["slope"] = math.radians(args.slope_deg)
    return with_fields(WheelParams(), **changes)


def _cmd_cycle(args) -> int:
    from rimless_jax.poincare import find_limit_cycle, walking_boundary

    params = _params(args)
    phi = math.radians(args.phi_deg)
    cyc = find_limit_cycle(phi, params, allow_outside=args.allow_outside)
    mult = complex(cyc.multipliers[0])
    out = {
        "theta_dot": float(cyc.theta_dot),
        "multiplier": mult.real if abs(mult.imag) < 1e-12 else [mult.real, mult.imag],
        "period": float(cyc.period),
        "speed": float(cyc.speed),
        "phi": phi,
        "slope": float(params.slope),
        "step_length": float(cyc.step_length),
        "energy_lost_per_impact": float(cyc.energy_lost),
        "phi_min": walking_boundary(params),
        "newton_iterations": int(cyc.iterations),
        "residual": float(cyc.residual),
    }
    if args.json:
        print(json.dumps(out))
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


def print_rows(title: str, rows: list[tuple[str, str]]) -> None:
    """The human-readable output of a command: a title and aligned (name, value) rows."""
    w = max(len(k) for k, _ in rows)
    print(title)
    for k, v in rows:
        print(f"  {k:<{w}}  {v}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rimless-jax",
        description="Differentiable simulator and optimiser for the torso-actuated rimless wheel.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    c = sub.add_parser("cycle", help="the reduced-model gait (limit cycle) for a torso angle and slope")
    c.add_argument("--phi-deg", type=float, default=PHI_PAPER_DEG, help="torso angle [deg] (default 18.26)")
    c.add_argument("--slope-deg", type=float, default=None, help="ground slope [deg], > 0 downhill (default 0)")
    c.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="override a parameter (l1, l2, m1, m2, I1, I2, g, slope [rad], n_spokes)")
    c.add_argument("--allow-outside", action="store_true", help="allow phi outside (slope, pi/2 + slope)")
    c.add_argument("--json", action="store_true", help="print one JSON object")
    c.set_defaults(func=_cmd_cycle)

    from rimless_jax.manipulator.cli import register as register_manipulator

    register_manipulator(sub)
    from rimless_jax.analysis.cli import register as register_roa

    register_roa(sub)
    from rimless_jax.design.cli import register as register_design
    from rimless_jax.gait.cli import register as register_optimal_torso

    register_optimal_torso(sub)
    register_design(sub)
    from rimless_jax.control.cli import register as register_simulate

    register_simulate(sub)
    from rimless_jax.experiments.cli import register as register_reproduce

    register_reproduce(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    # A repeated command reuses compiled executables (rimless_jax.compilation_cache; opt out
    # with RIMLESS_JAX_NO_CACHE=1). reproduce keeps its own cache beside its results.
    if args.command != "reproduce":
        from rimless_jax.compilation_cache import enable_compilation_cache

        enable_compilation_cache()
    try:
        return args.func(args)
    except RimlessError as e:
        print(f"rimless-jax {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
