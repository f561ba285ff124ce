"""Command line: ``rimless-jax <command>``.

Every command prints a human-readable table by default and one JSON object with
``--json``. Bad input raises :class:`RimlessError` inside the library (or a traced check's
``equinox.EquinoxRuntimeError``, or a usage error of the parser); here it becomes a one-line
message on stderr and exit status 2, with no traceback. Any other exception is a bug: its
traceback, a line asking for a report, and exit status 1.

One module per command, each with ``register(subparsers)`` (its flags; sets ``func``) and
``run(args) -> int``; the shared flag helpers are in :mod:`rimless_jax.cli.common`. Building
the parser imports no numerics (``--help`` answers at once): each ``run`` imports the
library it needs when it runs.
"""

from __future__ import annotations

import argparse
import sys
import traceback

from rimless_jax.cli import (
    continuation, cycle, design, manipulator, metastability, optimal_torso, reproduce, roa, simulate, tune,
)
import rimless_jax
from rimless_jax.cli.common import HelpFormatter, Parser, UsageError, note, set_quiet
from rimless_jax.errors import RimlessError

COMMANDS = (cycle, manipulator, roa, optimal_torso, design, simulate, continuation, metastability, tune, reproduce)
"""The command modules, in the order ``--help`` lists them."""


def build_parser() -> argparse.ArgumentParser:
    """The ``rimless-jax`` argument parser with every command registered (a :class:`Parser`:
    values may begin with ``-``; a usage error raises :class:`UsageError`)."""
    parser = Parser(
        prog="rimless-jax",
        description="Differentiable simulator and optimiser for the torso-actuated rimless wheel.",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"rimless-jax {rimless_jax.__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="command")
    for command in COMMANDS:
        p = command.register(sub)
        p.formatter_class = HelpFormatter  # every --help shows its defaults
        p.add_argument("--quiet", action="store_true",
                       help="no notes, progress bars or 'wrote FILE' lines on stderr (errors still print)")
    return parser


BUG_LINE = "rimless-jax: this is a bug; please report it with the command line above"
"""The last line on stderr after the traceback of an exception that is not bad input."""


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``), run the command, return its exit status.

    Returns:
        The command's status (0, or 1 where a command reports failures, e.g. ``reproduce``);
        2 after one line on stderr for bad input: a usage error, a :class:`RimlessError`, or an
        ``equinox.EquinoxRuntimeError`` (a traced check, reported by its message alone); 1 after
        the traceback and :data:`BUG_LINE` for any other exception. ``KeyboardInterrupt`` and
        ``SystemExit`` (``--help``) pass through.
    """
    try:
        args = build_parser().parse_args(argv)
    except UsageError as e:
        print(e, file=sys.stderr)
        return 2
    # A repeated command reuses compiled executables (rimless_jax.compilation_cache; opt out
    # with RIMLESS_JAX_NO_CACHE=1). reproduce keeps its own cache beside its results.
    set_quiet(args.quiet)
    from rimless_jax.compilation_cache import prefer_fast_cpu_compiles

    prefer_fast_cpu_compiles()  # ~20% less compile time; before JAX's CPU backend starts
    wants_devices = getattr(args, "host_devices", None)  # a command with long batches (roa --full)
    if wants_devices is not None and wants_devices(args):
        from rimless_jax.compilation_cache import prefer_host_devices

        prefer_host_devices()
    if args.command != "reproduce":
        from rimless_jax.compilation_cache import enable_compilation_cache, enable_exported_programs

        enable_compilation_cache()
        enable_exported_programs()  # no tracing either on a repeated command (gait programs)
        note(f"rimless-jax {args.command}: compiling on first use (a repeated command loads the compiled "
             "code from the cache) ...", interactive_only=True)
    try:
        return args.func(args)
    except RimlessError as e:
        print(f"rimless-jax {args.command}: error: {_one_line(str(e))}", file=sys.stderr)
        return 2
    except Exception as e:
        if _is_traced_check(e):
            print(f"rimless-jax {args.command}: error: {_runtime_message(e)}", file=sys.stderr)
            return 2
        traceback.print_exc()
        print(BUG_LINE, file=sys.stderr)
        return 1


def _is_traced_check(e: Exception) -> bool:
    """``e`` is an ``equinox.EquinoxRuntimeError`` (equinox is not imported for this: a command
    that raised one has imported it), or carries one (XLA may wrap it in its own runtime error)."""
    eqx = sys.modules.get("equinox")
    return (eqx is not None and isinstance(e, eqx.EquinoxRuntimeError)) or "EquinoxRuntimeError:" in str(e)


def _one_line(text: str) -> str:
    return " ".join(ln.strip() for ln in text.splitlines() if ln.strip())


def _runtime_message(e: Exception) -> str:
    """The check's own message in an ``EquinoxRuntimeError`` (whose text wraps it in the traced
    stack and debugging advice): the line ``equinox.EquinoxRuntimeError: <message>``, else the
    first line that is not stack."""
    lines = [ln.strip() for ln in str(e).splitlines() if ln.strip()]
    tag = "EquinoxRuntimeError:"
    for ln in lines:
        if tag in ln:
            return ln.split(tag, 1)[1].strip()
    body = [ln for ln in lines if not ln.startswith(("Above is the stack", "File ", "-"))]
    return body[0] if body else type(e).__name__


__all__ = ["BUG_LINE", "COMMANDS", "build_parser", "main"]
