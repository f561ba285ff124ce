"""``reproduce`` subcommand: every figure and table of the seeds
(:func:`rimless_jax.experiments.reproduce.reproduce`)."""

from __future__ import annotations

import argparse
import sys

from rimless_jax.cli.common import is_quiet
from rimless_jax.errors import RimlessError
from rimless_jax.experiments.stages import STAGES

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``reproduce`` subcommand."""
    p = subparsers.add_parser(
        "reproduce",
        help="regenerate every figure and table of the seeds: DIR/report.md, results.json, PNGs",
        description="Run every experiment stage on the paper's parameters (Table 1), write figures, "
        "results.json and report.md. Finished stages are reused on a rerun with the same DIR.",
    )
    p.add_argument("--out", default="results", metavar="DIR",
                   help="output directory, created if needed and checked writable first (default results/)")
    p.add_argument("--quick", action="store_true", help="coarser grids, fewer samples, unoptimised code (~1-1.5 min on 2 cores)")
    p.add_argument("--force", action="store_true", help="recompute stages even if finished results exist")
    p.add_argument("--only", default=None, metavar="STAGE,...",
                   help="run only these stages: " + ", ".join(s.name + (" (full runs only)" if s.full_only else "")
                                                               for s in STAGES))
    p.add_argument("--jobs", default="auto", metavar="N",
                   help="stages run at once, each in its own process (default auto: one per CPU, at most 4; "
                   "1: one after the other)")
    p.set_defaults(func=run)
    return p


def _jobs(text: str) -> int | None:
    """``--jobs``: "auto" (None) or an integer >= 1."""
    if text.strip().lower() == "auto":
        return None
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise RimlessError(f"--jobs must be 'auto' or an integer >= 1, got {text!r}")
    return n


def run(args: argparse.Namespace) -> int:
    """Run the stages; report failed ones on stderr; return 1 if any failed, else 0."""
    from rimless_jax.experiments.reproduce import reproduce

    only = None
    if args.only is not None:
        only = [s.strip() for s in args.only.split(",") if s.strip()]
        if not only:
            raise RimlessError(f"--only {args.only!r} names no stage; stages are: {', '.join(s.name for s in STAGES)}")
    results = reproduce(args.out, quick=args.quick, force=args.force, only=only, quiet=is_quiet(),
                        jobs=_jobs(args.jobs))
    failed = [n for n, r in results["stages"].items() if "error" in r]
    if not is_quiet():
        print(f"wrote {args.out}/report.md and {args.out}/results.json")
    if failed:
        for n in failed:
            rec = results["stages"][n]
            where = f"traceback in {rec['error_log']}" if rec.get("error_log") else "traceback above"
            print(f"rimless-jax reproduce: stage {n} failed: {rec['error']} ({where})", file=sys.stderr)
        return 1
    return 0
