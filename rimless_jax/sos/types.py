"""Array types of the SOS layer (jaxtyping annotations on numpy arrays; documentation only).

The SOS layer sits beside the stack and imports only the base, so it has its own aliases. A
monomial x^e = x_1^{e_1} … x_n^{e_n} is its exponent row e; a support or Gram basis is a
stack of k such rows.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float, Int

Exponents = Int[np.ndarray, "k n"]
"""k monomials in n variables as int64 exponent rows (a support or a Gram basis Z)."""
Symmetries = Int[np.ndarray, "r n"]
"""r sign symmetries x_i ↦ (−1)^{s_i} x_i as 0/1 rows s (``symmetry.sign_symmetries``)."""
Coefficients = Float[np.ndarray, "k"]
"""Numeric coefficients of k monomials (float64), in the order of their exponent rows."""
Points = Float[np.ndarray, "N n"]
"""N points of ℝⁿ at which a polynomial is evaluated."""

__all__ = ["Coefficients", "Exponents", "Points", "Symmetries"]
