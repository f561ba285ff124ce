"""Design variables and their bounds (Table 3.2, last rows of G in eq. 3.5).

Design variables are the squared link lengths ``α = (a1, a2) = (l1², l2²)`` (Table 3.2), in
which M (3.2) and tr H (3.4) are linear.  Bounds:

    l_min² <= a_i <= l_max²                      (α_l <= α <= α_u)
    sum_sq_min <= a1 + a2 <= sum_sq_max          (c_iᵀ α + d_i <= 0, i = 1, 2)

Thesis ambiguity (decision): §3.3 gives ``α_l = 0.1`` and ``α_u = 1.0`` "on the design
variables", but with α = l² the lower bound 0.1 on each a_i contradicts ``a1 + a2 <= 9/70``
(program infeasible), and Table 3.3's dynamic design has ``l1 = 0.1`` exactly, i.e. ``a1 = 0.01``.
So the box bounds are on the link *lengths*: ``0.1 m <= l_i <= 1.0 m``.  The affine rows
``c1 = (1, 1), d1 = -9/70`` and ``c2 = -(1, 1), d2 = 1/10`` are the sum range
``0.1 <= l1² + l2² <= 9/70`` (m²).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rimless_jax.errors import RimlessError

__all__ = ["DesignBounds"]


@dataclass(frozen=True)
class DesignBounds:
    """Box on link lengths [m] and range of ``l1² + l2²`` [m²]; defaults are Table 3.2.

    Only sign/finiteness is checked here; *inconsistent* bounds (empty design set) are
    detected by the solver and reported as an ``infeasible`` status.
    """

    l_min: float = 0.1
    l_max: float = 1.0
    sum_sq_min: float = 0.1
    sum_sq_max: float = 9.0 / 70.0

    def __post_init__(self) -> None:
        for name in ("l_min", "l_max", "sum_sq_min", "sum_sq_max"):
            v = getattr(self, name)
            if not math.isfinite(v) or v <= 0.0:
                raise RimlessError(f"DesignBounds.{name} = {v}: must be finite and > 0")

    def consistent(self) -> bool:
        """Is the design set non-empty? (closed form, used only to word error messages).

        Returns:
            True iff some (a1, a2) meets l_min² ≤ a_i ≤ l_max² and sum_sq_min ≤ a1 + a2 ≤ sum_sq_max.
        """
        lo, hi = self.l_min**2, self.l_max**2
        return lo <= hi and self.sum_sq_min <= self.sum_sq_max and (
            2 * lo <= self.sum_sq_max and self.sum_sq_min <= 2 * hi
        )

    def describe(self) -> str:
        """The bounds in words (for error messages)."""
        return (
            f"l_i in [{self.l_min:g}, {self.l_max:g}] m and l1²+l2² in "
            f"[{self.sum_sq_min:g}, {self.sum_sq_max:g}] m²"
        )
