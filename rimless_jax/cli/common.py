"""What every command shares: the argument parser (values that begin with ``-``, one-line
usage errors), checked number types, the wheel's parameters from ``--slope-deg``/``--set
NAME=VALUE``, and the two output forms (aligned rows, one JSON object)."""

from __future__ import annotations

import argparse
import math
import sys

from rimless_jax.errors import RimlessError

SLOPE_HELP = "ground slope [deg], > 0 downhill (default 0)"
SET_HELP = "override a parameter (l1, l2, m1, m2, I1, I2, g, slope [rad], n_spokes)"


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """argparse's defaults formatter, except where the help text already states its default
    (``"... (default 20)"``) or there is nothing to state (None, False, a suppressed default)."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text or any(action.default is v for v in (None, False, argparse.SUPPRESS)):
            return text
        return super()._get_help_string(action)


class UsageError(RimlessError):
    """A command line the parser refuses (unknown flag, missing or malformed value).

    ``str(e)`` is the whole one-line message, ``"<prog>: error: <what>"``.
    """


class Parser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` with two changes, inherited by the subcommands' parsers.

    * A value that begins with ``-`` is a value: ``--phi-deg -inf`` and ``--lower -0.1,0.01``
      parse as ``--phi-deg=-inf`` (argparse alone takes them for flags and answers "expected
      one argument"; it accepts only plain negative numbers such as ``-2``).
    * A usage error raises :class:`UsageError` (one line) instead of printing the usage and
      exiting, so :func:`rimless_jax.cli.main` reports it like any other bad input.
    """

    def __init__(self, *args, **kwargs):
        self._flags: set[str] = set()  # every option string (filled by add_argument) ...
        self._valued: set[str] = set()  # ... and those that take a value
        super().__init__(*args, **kwargs)

    def add_argument(self, *args, **kwargs):
        action = super().add_argument(*args, **kwargs)
        self._flags.update(action.option_strings)
        if action.nargs != 0:
            self._valued.update(action.option_strings)
        return action

    def parse_known_args(self, args=None, namespace=None):
        args = sys.argv[1:] if args is None else list(args)
        return super().parse_known_args(self.join_dash_values(args), namespace)

    def join_dash_values(self, args: list[str]) -> list[str]:
        """``[..., "--flag", "-value", ...]`` → ``[..., "--flag=-value", ...]`` for this parser's
        options that take a value (also a unique abbreviation such as ``--phi``), unless
        ``-value`` is itself an option (``-h``) or begins with ``--``; nothing after ``--``."""
        out, i = [], 0
        while i < len(args):
            tok = args[i]
            if tok == "--":
                return out + args[i:]
            nxt = args[i + 1] if i + 1 < len(args) else None
            if (nxt is not None and nxt.startswith("-") and not nxt.startswith("--")
                    and nxt.split("=", 1)[0] not in self._flags and self._takes_value(tok)):
                out.append(f"{tok}={nxt}")
                i += 2
                continue
            out.append(tok)
            i += 1
        return out

    def _takes_value(self, tok: str) -> bool:
        if not tok.startswith("--") or "=" in tok:
            return False
        if tok in self._flags:
            return tok in self._valued
        matches = [o for o in self._flags if o.startswith(tok)]
        return len(matches) == 1 and matches[0] in self._valued

    def error(self, message: str):
        raise UsageError(f"{self.prog}: error: {message}")


def _number(text: str, ok=lambda v: True, rule: str = "") -> float:
    """``text`` as a finite float satisfying ``ok`` (argparse types: the message names the flag)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    if not ok(v):
        raise argparse.ArgumentTypeError(f"must be {rule}, got {text!r}")
    return v


def finite_float(text: str) -> float:
    """argparse type: a finite number."""
    return _number(text)


def nonnegative_float(text: str) -> float:
    """argparse type: a finite number >= 0."""
    return _number(text, lambda v: v >= 0, ">= 0")


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    return _number(text, lambda v: v > 0, "> 0")


def number_list(text: str, flag: str, count: int | None = None, names: str = "") -> list[float]:
    """``--flag a,b,...`` → the finite numbers a, b, ... (exactly ``count`` of them when given).

    Raises:
        RimlessError: naming ``flag``, when an item is not a finite number or the count differs.
    """
    try:
        vals = [float(t) for t in text.split(",")]
    except ValueError:
        vals = []
    if not vals or not all(math.isfinite(v) for v in vals) or (count is not None and len(vals) != count):
        how = {None: "comma-separated", 2: "two", 4: "four"}.get(count, str(count))
        raise RimlessError(f"{flag} expects {how} finite numbers{' ' + names if names else ''}, got {text!r}")
    return vals


def add_slope_argument(p: argparse.ArgumentParser, text: str = SLOPE_HELP) -> None:
    """Add ``--slope-deg`` (read by :func:`wheel_params`)."""
    p.add_argument("--slope-deg", type=finite_float, default=None, help=text)


def add_set_argument(p: argparse.ArgumentParser, text: str = SET_HELP) -> None:
    """Add ``--set NAME=VALUE``, repeatable (read by :func:`wheel_params`)."""
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help=text)


def add_json_argument(p: argparse.ArgumentParser, text: str = "print one JSON object") -> None:
    """Add ``--json`` (print one JSON object instead of the table)."""
    p.add_argument("--json", action="store_true", help=text)


def parse_sets(items: list[str] | None) -> dict:
    """``--set NAME=VALUE`` items → {NAME: float} (``n_spokes``: int).

    Raises:
        RimlessError: an item without ``=`` or without a name, or a value that is not a number.
    """
    out = {}
    for item in items or []:
        name, eq, value = item.partition("=")
        name = name.strip()
        if not eq or not name:
            raise RimlessError(f"--set expects NAME=VALUE, got {item!r}")
        try:
            out[name] = int(value) if name == "n_spokes" else float(value)
        except ValueError:
            what = "an integer" if name == "n_spokes" else "a number"
            raise RimlessError(f"--set {name}: {value!r} is not {what}") from None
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


_QUIET = False


def set_quiet(quiet: bool) -> None:
    """``--quiet``: no notes, progress bars or "wrote FILE" lines on stderr (errors still print)."""
    global _QUIET
    _QUIET = bool(quiet)


def is_quiet() -> bool:
    """Is ``--quiet`` in effect for this command?"""
    return _QUIET


def note(message: str, *, interactive_only: bool = False) -> None:
    """A progress note on stderr (never stdout, which holds the table or the JSON), unless
    ``--quiet``; ``interactive_only`` notes (the "compiling" line) only when stderr is a terminal."""
    if _QUIET or (interactive_only and not sys.stderr.isatty()):
        return
    print(message, file=sys.stderr, flush=True)


def print_json(obj, units: dict[str, str] | None = None) -> None:
    """The ``--json`` output of a command: ``obj`` as one line of strict JSON (NaN/inf → null;
    one encoder for every command: :func:`rimless_jax.results.dumps`), with a ``"units"`` object
    giving the unit of every numeric key in it (:data:`rimless_jax.results.UNITS`, and ``units``
    for keys whose unit depends on the command's arguments)."""
    from rimless_jax.results import dumps, to_jsonable, units_of

    data = to_jsonable(obj)
    if isinstance(data, dict):
        data = {**data, "units": dict(sorted({**units_of(data), **(units or {})}.items()))}
    print(dumps(data))


__all__ = [
    "is_quiet",
    "note",
    "set_quiet",
    "Parser", "UsageError", "add_json_argument", "add_set_argument", "add_slope_argument", "finite_float",
    "nonnegative_float", "number_list", "parse_sets", "positive_float", "print_json", "print_rows", "wheel_params",
]
