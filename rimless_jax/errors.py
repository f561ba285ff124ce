"""The one exception type the package raises for bad input or impossible requests.

The CLI catches :class:`RimlessError`, prints its message on one line to stderr and exits
non-zero; every message names the offending field (or the reason) and what to do.
"""


class RimlessError(ValueError):
    """Bad parameters or an impossible request (no gait, infeasible program, ...)."""
