"""Planar two-link manipulator in polynomial form (thesis §3.2, Table 3.1).

Indeterminates (Table 3.1), in this variable order::

    x1 = cos θ1,  y1 = sin θ1,  x2 = cos θ2,  y2 = sin θ2      (absolute joint angles)

with the circle constraints ``x_i² + y_i² - 1 = 0``.  The design enters through the squared
link lengths ``a_i = l_i²`` (Table 3.2, Remark 3.2.1), in which the manipulability matrix is
linear: that is what makes the design program convex.

Masses (not given in the thesis; our choice)
---------------------------------------------
Eq. (3.4) needs ``m1, m2, I1, I2`` but the thesis never states them.  ``Masses()`` defaults to
``m1 = 1 kg, m2 = 2 kg, I1 = I2 = 0`` (inertia about each link's centre of mass neglected).  We
inferred these by solving the two GDI equations of Table 3.3 for ``(m1, m2)`` with ``I = 0``:
the solution is ``(1.0007, 1.99993)``, and ``(1, 2)`` reproduce GDI = 0.89354 and 0.95012 to all
five printed digits.  Use :func:`rimless_jax.manipulator.gdi_mass_dependence` to see how GDI
moves with each of the four numbers.

The numeric functions below (``*_numeric``) take angle arrays and are written with
``jax.numpy`` so they can be differentiated (gradient cross-check) and vectorised (sampling).
"""

from __future__ import annotations

from dataclasses import dataclass

import cvxpy as cp
import jax.numpy as jnp

from rimless_jax.errors import RimlessError
from rimless_jax.model.types import AngleBatch, Matrix2Batch
from rimless_jax.sos import Poly, variables

__all__ = [
    "NX",
    "Masses",
    "indeterminates",
    "jacobian_poly",
    "manipulability_poly",
    "mass_matrix_poly",
    "mass_matrix_entries",
    "jacobian_numeric",
    "manipulability_numeric",
    "mass_matrix_numeric",
]

NX = 4  # indeterminates x1, y1, x2, y2

Scalar = float | cp.Expression


@dataclass(frozen=True)
class Masses:
    """Link masses [kg] and centroidal inertias [kg m²] of eq. (3.4); see the module docstring."""

    m1: float = 1.0
    m2: float = 2.0
    I1: float = 0.0
    I2: float = 0.0

    def __post_init__(self) -> None:
        for name in ("m1", "m2", "I1", "I2"):
            v = getattr(self, name)
            if not (v >= 0.0 and v < float("inf")):
                raise RimlessError(f"Masses.{name} = {v}: must be finite and >= 0")
        if self.m1 + self.m2 <= 0.0:
            raise RimlessError("Masses: m1 + m2 must be > 0 (a massless arm has no GDI trade-off)")

    def trace_coefficients(self) -> tuple[float, float, float]:
        """``(c0, c1, c2)`` with ``tr H = c0 + c1 a1 + c2 a2`` (eq. 3.4, Remark 3.4.1).

        ``m = m1 + 4 m2``, so ``c1 = m/4`` and ``c2 = m2/4``; ``c0 = I1 + I2``.

        Returns:
            (c0 [kg m²], c1 [kg], c2 [kg]).
        """
        return self.I1 + self.I2, (self.m1 + 4.0 * self.m2) / 4.0, self.m2 / 4.0


def indeterminates() -> tuple[Poly, Poly, Poly, Poly]:
    """The indeterminates of Table 3.1.

    Returns:
        ``(x1, y1, x2, y2)`` = (cos θ1, sin θ1, cos θ2, sin θ2) as polynomials in 4 variables.
    """
    x1, y1, x2, y2 = variables(NX)
    return x1, y1, x2, y2


def jacobian_poly(l1: Scalar, l2: Scalar) -> list[list[Poly]]:
    """Eq. (3.1): ``J = [[-l1 y1, -l2 y2], [l1 x1, l2 x2]]`` (absolute angles).

    Arguments:
        l1: first link length [m] (a number or a cvxpy scalar).
        l2: second link length [m].

    Returns:
        J as a 2×2 list of polynomials in (x1, y1, x2, y2).
    """
    x1, y1, x2, y2 = indeterminates()
    return [[-(y1 * l1), -(y2 * l2)], [x1 * l1, x2 * l2]]


def manipulability_poly(a1: Scalar, a2: Scalar) -> list[list[Poly]]:
    """Eq. (3.2): ``M = J Jᵀ = Σ_k a_k [[y_k², -x_k y_k], [-x_k y_k, x_k²]]``, ``a_k = l_k²``.

    Linear in ``(a1, a2)``, so ``a`` may be cvxpy variables or parameters.

    Arguments:
        a1: l1² [m²] (a number or a cvxpy scalar).
        a2: l2² [m²].

    Returns:
        M as a 2×2 list of polynomials in (x1, y1, x2, y2).
    """
    x1, y1, x2, y2 = indeterminates()
    out = [[Poly.zero(NX), Poly.zero(NX)], [Poly.zero(NX), Poly.zero(NX)]]
    for a, x, y in ((a1, x1, y1), (a2, x2, y2)):
        blk = [[y * y, -(x * y)], [-(x * y), x * x]]
        for i in range(2):
            for j in range(2):
                out[i][j] = out[i][j] + blk[i][j] * a
    return out


def mass_matrix_poly(h11: Scalar, h22: Scalar, h12: Scalar) -> list[list[Poly]]:
    """Eq. (3.4) with its three design-dependent numbers kept symbolic::

        H = [[h11, h12 c], [h12 c, h22]],  c = x1 x2 + y1 y2 = cos(θ1 - θ2),
        h11 = I1 + m l1²/4,  h22 = I2 + m2 l2²/4,  h12 = m2 l1 l2 / 2,  m = m1 + 4 m2.

    ``h12`` is not linear in ``(a1, a2)`` (it is ``√(a1 a2)``), which is why the design
    program uses ``tr H`` instead (Remark 3.4.1); H itself is only needed at a fixed design.

    Arguments:
        h11: I1 + m l1²/4 [kg m²] (a number or a cvxpy scalar).
        h22: I2 + m2 l2²/4 [kg m²].
        h12: m2 l1 l2 / 2 [kg m²].

    Returns:
        H as a 2×2 list of polynomials in (x1, y1, x2, y2).
    """
    x1, y1, x2, y2 = indeterminates()
    c = x1 * x2 + y1 * y2
    one = Poly.constant(1.0, NX)
    return [[one * h11, c * h12], [c * h12, one * h22]]


def mass_matrix_entries(l1: float, l2: float, masses: Masses) -> tuple[float, float, float]:
    """``(h11, h22, h12)`` of eq. (3.4) at a design.

    Arguments:
        l1: first link length [m].
        l2: second link length [m].
        masses: link masses and inertias.

    Returns:
        (I1 + m l1²/4, I2 + m2 l2²/4, m2 l1 l2/2) [kg m²], m = m1 + 4 m2.
    """
    m = masses.m1 + 4.0 * masses.m2
    return (
        masses.I1 + 0.25 * m * l1 * l1,
        masses.I2 + 0.25 * masses.m2 * l2 * l2,
        0.5 * masses.m2 * l1 * l2,
    )


# ---- numeric (JAX) versions, from the angles directly ----------------------------------------
def jacobian_numeric(theta1: AngleBatch, theta2: AngleBatch, l1: float, l2: float) -> Matrix2Batch:
    """Eq. (3.1) from angles.

    Arguments:
        theta1: absolute angle of link 1 [rad] (any shape, broadcast with ``theta2``).
        theta2: absolute angle of link 2 [rad].
        l1: first link length [m].
        l2: second link length [m].

    Returns:
        J [m], shape ``(..., 2, 2)``.
    """
    row0 = jnp.stack([-l1 * jnp.sin(theta1), -l2 * jnp.sin(theta2)], axis=-1)
    row1 = jnp.stack([l1 * jnp.cos(theta1), l2 * jnp.cos(theta2)], axis=-1)
    return jnp.stack([row0, row1], axis=-2)


def manipulability_numeric(theta1: AngleBatch, theta2: AngleBatch, l1: float, l2: float) -> Matrix2Batch:
    """``M = J Jᵀ`` (eq. 3.2) from angles.

    Arguments:
        theta1: absolute angle of link 1 [rad] (any shape, broadcast with ``theta2``).
        theta2: absolute angle of link 2 [rad].
        l1: first link length [m].
        l2: second link length [m].

    Returns:
        M [m²], shape ``(..., 2, 2)``.
    """
    j = jacobian_numeric(theta1, theta2, l1, l2)
    return j @ jnp.swapaxes(j, -1, -2)


def mass_matrix_numeric(
    theta1: AngleBatch, theta2: AngleBatch, l1: float, l2: float, masses: Masses
) -> Matrix2Batch:
    """Eq. (3.4) from angles.

    Arguments:
        theta1: absolute angle of link 1 [rad] (any shape, broadcast with ``theta2``).
        theta2: absolute angle of link 2 [rad].
        l1: first link length [m].
        l2: second link length [m].
        masses: link masses and inertias.

    Returns:
        H [kg m²], shape ``(..., 2, 2)``.
    """
    m = masses.m1 + 4.0 * masses.m2
    c = jnp.cos(theta1 - theta2)
    h11 = (masses.I1 + 0.25 * m * l1**2) * jnp.ones_like(c)
    h22 = (masses.I2 + 0.25 * masses.m2 * l2**2) * jnp.ones_like(c)
    h12 = 0.5 * masses.m2 * l1 * l2 * c
    return jnp.stack([jnp.stack([h11, h12], -1), jnp.stack([h12, h22], -1)], -2)
