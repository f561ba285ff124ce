"""SOS constraints by the Gram-matrix method (Theorem 2.1.1).

``p`` is a sum of squares iff ``p(x) = Z(x)ᵀ Q Z(x)`` for some ``Q ⪰ 0``, where ``Z`` is a
monomial basis (by default the Newton-polytope half-degree basis of ``p``).  Matching the
coefficient of every monomial ``x^m`` on both sides gives the linear constraints

    Σ_{(i, j): Z_i Z_j = x^m} Q_ij = p_m,

so "p is SOS" becomes an LMI in ``Q`` and the (affine) coefficients of ``p`` (Theorem 2.1.3).
With sign symmetries (:mod:`rimless_jax.sos.symmetry`) Q is block diagonal, one PSD block
per parity class of Z.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from rimless_jax.sos.monomials import newton_half_basis
from rimless_jax.sos.poly import Poly
from rimless_jax.sos.symmetry import parity_classes
from rimless_jax.sos.types import Exponents, Symmetries

__all__ = ["GramCertificate", "sos_constraint", "sos_poly", "free_poly"]


@dataclass(frozen=True)
class GramCertificate:
    """``poly = Σ_b Z_bᵀ Q_b Z_b`` with every ``Q_b ⪰ 0``.

    ``blocks`` lists ``(Z_b, Q_b)``; ``constraints`` go into the cvxpy problem.
    """

    blocks: list[tuple[Exponents, cp.Variable]]
    """(Z_b, Q_b) per block: the basis monomials and their PSD Gram variable."""
    poly: Poly
    """The polynomial certified SOS."""
    constraints: list[cp.Constraint] = field(default_factory=list)
    """The coefficient-matching constraints (the Q_b carry PSD=True)."""

    @property
    def basis(self) -> Exponents:
        """All Gram-basis monomials (the union of the blocks)."""
        n = self.poly.nvars
        return np.vstack([b for b, _ in self.blocks]) if self.blocks else np.zeros((0, n), np.int64)

    @property
    def sizes(self) -> list[int]:
        """The block sizes len(Z_b)."""
        return [len(b) for b, _ in self.blocks]

    def gram_values(self) -> list[np.ndarray]:
        """The solved Gram matrices Q_b (float64), after a solve."""
        return [np.asarray(q.value, dtype=np.float64) for _, q in self.blocks]

    def check(self) -> tuple[float, float]:
        """How exactly the solved certificate holds.

        An interior-point solution meets both only to solver tolerance (~1e-8): the certificate
        is exact up to these two numbers.

        Returns:
            (min eigenvalue over the Q_b, max |coefficient of p − Σ Z_bᵀ Q_b Z_b|).
        """
        min_eig = min((float(np.linalg.eigvalsh(q).min()) for q in self.gram_values()), default=0.0)
        zqz = Poly.zero(self.poly.nvars)
        for (b, _), q in zip(self.blocks, self.gram_values()):
            zqz = zqz + _gram_poly(b, q.reshape(-1))
        diff = self.poly.value() - zqz
        return min_eig, float(np.abs(diff.coef).max()) if diff.coef.size else 0.0


def _pair_map(basis: np.ndarray) -> tuple[np.ndarray, sp.csr_matrix]:
    """Support of ``ZᵀQZ`` and the sparse map ``vec(Q) -> coefficients`` on it."""
    k, n = basis.shape
    pairs = (basis[:, None, :] + basis[None, :, :]).reshape(-1, n)
    support, inv = np.unique(pairs, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    mat = sp.csr_matrix((np.ones(k * k), (inv, np.arange(k * k))), shape=(len(support), k * k))
    return support, mat


def _gram_poly(basis: np.ndarray, vec_q: np.ndarray | cp.Expression) -> Poly:
    support, mat = _pair_map(basis)
    return Poly(support, mat @ vec_q)


def _blocks(basis: np.ndarray, symmetries: np.ndarray | None) -> list[tuple[np.ndarray, cp.Variable]]:
    out = []
    for b in parity_classes(basis, symmetries):
        if len(b):
            out.append((b, cp.Variable((len(b), len(b)), PSD=True)))
    return out


def _blocks_poly(blocks: list[tuple[np.ndarray, cp.Variable]], nvars: int) -> Poly:
    p = Poly.zero(nvars)
    for b, q in blocks:
        p = p + _gram_poly(b, cp.vec(q, order="F"))  # Q symmetric: vec order is immaterial
    return p


def sos_poly(basis: Exponents, symmetries: Symmetries | None = None) -> tuple[Poly, GramCertificate]:
    """A new SOS decision polynomial ``σ = Zᵀ Q Z`` (``Q ⪰ 0``, block diagonal by symmetry).

    Used for the SOS multipliers of the S-procedure (Lemma 2.1.2).

    Arguments:
        basis: the Gram basis Z.
        symmetries: sign symmetries that split Q into blocks (None: one block).

    Returns:
        (σ with cvxpy coefficients, its :class:`GramCertificate`).
    """
    basis = np.asarray(basis, dtype=np.int64)
    blocks = _blocks(basis, symmetries)
    p = _blocks_poly(blocks, basis.shape[1])
    return p, GramCertificate(blocks, p, [])


def free_poly(support: Exponents) -> Poly:
    """A polynomial with free (unconstrained) coefficients on ``support``.

    Multipliers of equality constraints ``h(x) = 0`` are free: ``λ h`` vanishes on the set
    whatever the sign of ``λ`` (and eq. 12's multiplier λ of dV is free).

    Arguments:
        support: the monomials of λ.

    Returns:
        λ with one new ``cp.Variable`` coefficient per monomial.
    """
    support = np.asarray(support, dtype=np.int64)
    return Poly(support, cp.Variable(len(support)))


def sos_constraint(
    p: Poly, basis: Exponents | None = None, symmetries: Symmetries | None = None
) -> GramCertificate:
    """Constrain ``p`` (affine coefficients) to be SOS: ``p = Zᵀ Q Z``, ``Q ⪰ 0`` (Thm 2.1.1).

    A monomial of ``p`` not reachable by ``Z_i Z_j`` gets the constraint ``p_m = 0``, so a
    numeric nonzero there makes the program infeasible rather than raising.

    Arguments:
        p: the polynomial (numeric or affine cvxpy coefficients).
        basis: the Gram basis Z; None: :func:`~rimless_jax.sos.monomials.newton_half_basis` of
            ``supp p``.
        symmetries: sign symmetries (from :func:`~rimless_jax.sos.symmetry.sign_symmetries`)
            that block Q; None: one block.

    Returns:
        The :class:`GramCertificate`; add its ``constraints`` to the cvxpy problem.
    """
    if basis is None:
        supp = p.exps if not p.numeric else p.exps[np.abs(p.coef) > 0]
        basis = newton_half_basis(supp)
    basis = np.asarray(basis, dtype=np.int64)
    n = p.nvars
    blocks = _blocks(basis, symmetries)
    if not blocks:  # Z empty: p must vanish identically
        if len(p.exps) == 0:
            return GramCertificate([], p, [])
        if p.numeric:  # a constant verdict, as a constraint cvxpy accepts (infeasible if False)
            vanishes = bool(np.all(np.asarray(p.coef) == 0))
            return GramCertificate([], p, [cp.Constant(0.0) == (0.0 if vanishes else 1.0)])
        return GramCertificate([], p, [p.coef == 0])
    zqz = _blocks_poly(blocks, n)
    support = np.unique(np.vstack([zqz.exps, p.exps]), axis=0).reshape(-1, n)
    return GramCertificate(blocks, p, [zqz.align(support) == p.align(support)])
