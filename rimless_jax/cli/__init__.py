"""Command line: ``rimless-jax <command>``.

Every command prints a human-readable table by default and one JSON object with
``--json``. Bad input raises :class:`RimlessError` inside the library; here it becomes a
one-line message on stderr and exit status 2, with no traceback.

One module per command, each with ``register(subparsers)`` (its flags; sets ``func``) and
``run(args) -> int``; the shared flag helpers are in :mod:`rimless_jax.cli.common`. Building
the parser imports no numerics (``--help`` answers at once): each ``run`` imports the
library it needs when it runs.
"""

from __future__ import annotations

import argparse
import sys

from rimless_jax.cli import cycle, design, manipulator, optimal_torso, reproduce, roa, simulate
from rimless_jax.errors import RimlessError

COMMANDS = (cycle, manipulator, roa, optimal_torso, design, simulate, reproduce)
"""The command modules, in the order ``--help`` lists them."""


def build_parser() -> argparse.ArgumentParser:
    """The ``rimless-jax`` argument parser with every command registered."""
    parser = argparse.ArgumentParser(
        prog="rimless-jax",
        description="Differentiable simulator and optimiser for the torso-actuated rimless wheel.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``), run the command, return its exit status.

    A :class:`RimlessError` becomes one line on stderr and exit status 2.
    """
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


__all__ = ["COMMANDS", "build_parser", "main"]
