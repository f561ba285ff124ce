"""What every command shares: the wheel's parameters from ``--slope-deg``/``--set NAME=VALUE``,
and the two output forms (aligned rows, one JSON object)."""

from __future__ import annotations

import argparse
import math

from rimless_jax.errors import RimlessError

SLOPE_HELP = "ground slope [deg], > 0 downhill (default 0)"
SET_HELP = "override a parameter (l1, l2, m1, m2, I1, I2, g, slope [rad], n_spokes)"


def add_slope_argument(p: argparse.ArgumentParser, text: str = SLOPE_HELP) -> None:
    """Add ``--slope-deg`` (read by :func:`wheel_params`)."""
    p.add_argument("--slope-deg", type=float, default=None, help=text)


def add_set_argument(p: argparse.ArgumentParser, text: str = SET_HELP) -> None:
    """Add ``--set NAME=VALUE``, repeatable (read by :func:`wheel_params`)."""
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help=text)


def add_json_argument(p: argparse.ArgumentParser, text: str = "print one JSON object") -> None:
    """Add ``--json`` (print one JSON object instead of the table)."""
    p.add_argument("--json", action="store_true", help=text)


def parse_sets(items: list[str] | None) -> dict:
    """``--set NAME=VALUE`` items → {NAME: float} (``n_spokes``: int).

    Raises:
        RimlessError: an item without ``=``, or a value that is not a number.
    """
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


def wheel_params(args: argparse.Namespace):
    """The ``WheelParams`` of ``args.set`` and ``args.slope_deg`` over the defaults (Table 1).

    Raises:
        RimlessError: a bad ``--set``, the slope given twice, or a parameter out of range.
    """
    from rimless_jax.model import WheelParams, with_fields

    changes = parse_sets(args.set)
    if args.slope_deg is not None:
        if "slope" in changes:
            raise RimlessError("give the slope once: either --slope-deg or --set slope=")
        changes["slope"] = math.radians(args.slope_deg)
    return with_fields(WheelParams(), **changes)


def print_rows(title: str, rows: list[tuple[str, str]]) -> None:
    """The human-readable output of a command: a title and aligned (name, value) rows."""
    w = max(len(k) for k, _ in rows)
    print(title)
    for k, v in rows:
        print(f"  {k:<{w}}  {v}")


def print_json(obj) -> None:
    """The ``--json`` output of a command: ``obj`` as one line of strict JSON (NaN/inf → null;
    one encoder for every command: :func:`rimless_jax.results.dumps`)."""
    from rimless_jax.results import dumps

    print(dumps(obj))


__all__ = ["add_json_argument", "add_set_argument", "add_slope_argument", "parse_sets", "print_json", "print_rows", "wheel_params"]
