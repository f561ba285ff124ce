"""The workspace W of the design problem: constraints G of (3.5) / Table 3.2.

In ``g >= 0`` form (the negation of the thesis's ``G <= 0``), with ``c = x1 x2 + y1 y2 =
cos(θ1 - θ2)``::

    g1 = y2                     >= 0    elbow-out: sin θ2 >= 0
    g2 = x2 y1 - x1 y2          >= 0    elbow-out: sin(θ1 - θ2) >= 0
    g3 = ε - c                  >= 0    non-singular
    g4 = ε + c                  >= 0    non-singular  (so |cos(θ1 - θ2)| <= ε)
    h_i = x_i² + y_i² - 1        = 0    circle constraints (Table 3.1)

Thesis erratum (decision): (3.5) prints the fourth row as ``ε - x1x2 - y1y2 <= 0``, which with
the third row would force ``cos(θ1 - θ2) = ε`` exactly; Table 3.2 says ε bounds
``|cos(θ1 - θ2)|``, so we use ``-ε - c <= 0``.  Both readings give the same Table 3.3 numbers:
M's eigenvalues and λ_max(H) depend on the configuration only through ``c²`` and are extreme at
``|c| = ε``, which both sets contain.

On W the relative angle ``δ = θ1 - θ2`` lies in ``[arccos ε, arccos(-ε)]`` and ``θ2 ∈ [0, π]``;
:meth:`Workspace.sample` uses this to lay a grid that includes the boundary, and
:meth:`Workspace.contains` checks samples against the polynomials themselves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rimless_jax.errors import RimlessError
from rimless_jax.manipulator.kinematics import indeterminates
from rimless_jax.model.types import AngleBatch
from rimless_jax.sos import Poly

__all__ = ["Workspace"]


@dataclass(frozen=True)
class Workspace:
    """W = {circle constraints, g_k >= 0}; ``eps`` is β1 of Table 3.2."""

    eps: float = 0.5

    def __post_init__(self) -> None:
        if not (0.0 < self.eps < 1.0):
            raise RimlessError(f"Workspace.eps = {self.eps}: must lie in (0, 1) (bound on |cos(θ1-θ2)|)")

    def equalities(self) -> list[Poly]:
        """The circle constraints of Table 3.1.

        Returns:
            ``[x1² + y1² − 1, x2² + y2² − 1]`` (each = 0 on W).
        """
        x1, y1, x2, y2 = indeterminates()
        return [x1 * x1 + y1 * y1 - 1.0, x2 * x2 + y2 * y2 - 1.0]

    def leading_monomials(self) -> np.ndarray:
        """Leading monomials ``y1², y2²`` of the circle polynomials (a Gröbner basis).

        Gram-basis monomials divisible by them are redundant modulo the circles
        (:func:`rimless_jax.sos.drop_divisible`).

        Returns:
            (2, 4) int64 exponent rows of y1², y2² in (x1, y1, x2, y2).
        """
        return np.array([[0, 2, 0, 0], [0, 0, 0, 2]], dtype=np.int64)

    def inequalities(self) -> list[Poly]:
        """The workspace inequalities (``-G`` of eq. 3.5 without the design rows).

        Returns:
            ``[g1, g2, g3, g4]`` = [y2, x2 y1 − x1 y2, ε − c, ε + c] (each ≥ 0 on W),
            c = cos(θ1 − θ2).
        """
        x1, y1, x2, y2 = indeterminates()
        c = x1 * x2 + y1 * y2
        return [y2, x2 * y1 - x1 * y2, self.eps - c, c + self.eps]

    def sample(self, n: int = 201) -> tuple[np.ndarray, np.ndarray]:
        """An ``n × n`` grid ``(θ1, θ2)`` over W including its boundary.

        θ2 ∈ [0, π] and δ = θ1 − θ2 ∈ [arccos ε, arccos(−ε)], n values each.

        Arguments:
            n: grid points per axis (≥ 2).

        Returns:
            (θ1, θ2) [rad], flattened arrays of n² samples.

        Raises:
            RimlessError: n < 2.
        """
        if n < 2:
            raise RimlessError(f"Workspace.sample: n = {n}, need n >= 2")
        th2 = np.linspace(0.0, np.pi, n)
        delta = np.linspace(np.arccos(self.eps), np.arccos(-self.eps), n)
        t2, d = np.meshgrid(th2, delta, indexing="ij")
        return (t2 + d).reshape(-1), t2.reshape(-1)

    def points(self, theta1: AngleBatch, theta2: AngleBatch) -> np.ndarray:
        """Indeterminate values of angle samples (Table 3.1).

        Arguments:
            theta1: N absolute angles of link 1 [rad].
            theta2: N absolute angles of link 2 [rad].

        Returns:
            ``(x1, y1, x2, y2)`` = (cos θ1, sin θ1, cos θ2, sin θ2), shape ``(N, 4)``.
        """
        return np.stack([np.cos(theta1), np.sin(theta1), np.cos(theta2), np.sin(theta2)], axis=1)

    def contains(self, theta1: AngleBatch, theta2: AngleBatch, tol: float = 1e-9) -> np.ndarray:
        """Which samples satisfy every constraint polynomial of W (to ``tol``).

        Arguments:
            theta1: N absolute angles of link 1 [rad].
            theta2: N absolute angles of link 2 [rad].
            tol: allowed violation of each h = 0 and g ≥ 0.

        Returns:
            (N,) boolean mask.
        """
        pts = self.points(theta1, theta2)
        ok = np.ones(len(pts), dtype=bool)
        for h in self.equalities():
            ok &= np.abs(h(pts)) <= tol
        for g in self.inequalities():
            ok &= g(pts) >= -tol
        return ok

