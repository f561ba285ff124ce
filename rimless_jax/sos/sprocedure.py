"""Nonnegativity on a semialgebraic set by the S-procedure (Lemma 2.1.2, with equalities).

To certify ``p(x) >= 0`` on ``S = {x : h_i(x) = 0, g_j(x) >= 0}`` find polynomials with

    p - Σ_i λ_i h_i - Σ_j σ_j g_j   SOS,    σ_j SOS,    λ_i free,

because on ``S`` the right-hand terms are ``>= 0`` (σ_j g_j) or ``= 0`` (λ_i h_i).  Multipliers of
equalities such as the circle constraint ``x² + y² - 1 = 0`` are free polynomials; multipliers
of inequalities are SOS.  The multiplier degrees fix the level of the hierarchy: by default every
product is capped at the even degree ``D = 2⌈max deg / 2⌉``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np

from rimless_jax.sos.gram import GramCertificate, free_poly, sos_constraint, sos_poly
from rimless_jax.sos.monomials import monomials, newton_half_basis
from rimless_jax.sos.poly import Poly
from rimless_jax.sos.symmetry import drop_divisible, invariant_rows, sign_symmetries
from rimless_jax.sos.types import Exponents

__all__ = ["SProcedureCertificate", "s_procedure", "certificate_degree"]


@dataclass(frozen=True)
class SProcedureCertificate:
    """``p = s0 + Σ λ_i h_i + Σ σ_j g_j``; ``constraints`` go into the cvxpy problem."""

    s0: GramCertificate
    """The SOS remainder p − Σ λ_i h_i − Σ σ_j g_j."""
    eq_multipliers: list[Poly] = field(default_factory=list)
    """The free multipliers λ_i."""
    ineq_multipliers: list[GramCertificate] = field(default_factory=list)
    """The SOS multipliers σ_j."""

    @property
    def constraints(self) -> list[cp.Constraint]:
        """All constraints of the certificate (s0's and every σ_j's)."""
        cons = list(self.s0.constraints)
        for c in self.ineq_multipliers:
            cons += c.constraints
        return cons


def certificate_degree(p: Poly, *polys: Poly) -> int:
    """Smallest even degree ``>=`` the degrees of ``p`` and the constraint polynomials.

    Arguments:
        p: the polynomial to certify.
        polys: the constraint polynomials.

    Returns:
        D = 2⌈max deg / 2⌉.
    """
    d = max([p.degree, *[q.degree for q in polys]])
    return d + (d % 2)


def s_procedure(
    p: Poly,
    equalities: Sequence[Poly] = (),
    inequalities: Sequence[Poly] = (),
    *,
    degree: int | None = None,
    eq_supports: Sequence[Exponents] | None = None,
    ineq_bases: Sequence[Exponents] | None = None,
    basis: Exponents | None = None,
    symmetry: bool = True,
    leading: Exponents | None = None,
) -> SProcedureCertificate:
    """Constrain ``p >= 0`` on ``{h = 0, g >= 0}`` (sufficient condition, Lemma 2.1.2).

    ``eq_supports[i]`` is the monomial support of ``λ_i`` (default: all monomials of degree
    ``<= D - deg h_i``); ``ineq_bases[j]`` is the Gram basis of ``σ_j`` (default: all monomials of
    degree ``<= (D - deg g_j) // 2``); ``basis`` is the Gram basis of ``s0`` (default: Newton).

    ``symmetry``: detect the sign symmetries shared by ``p`` and every ``h_i``, ``g_j`` and use
    invariant multipliers with block-diagonal Gram matrices (no loss: see
    :mod:`rimless_jax.sos.symmetry`).  ``leading``: leading monomials of a Gröbner basis of the
    ``h_i`` (e.g. ``y²`` for ``x² + y² - 1``); Gram-basis monomials divisible by them are dropped
    from ``s0`` (valid when the ``λ_i`` have full degree ``D - deg h_i``).

    Arguments:
        p: the polynomial to certify (numeric or affine cvxpy coefficients).
        equalities: the h_i.
        inequalities: the g_j.
        degree: D (default: :func:`certificate_degree`).
        eq_supports: supports of the λ_i (see above).
        ineq_bases: Gram bases of the σ_j (see above).
        basis: Gram basis of s0 (see above).
        symmetry: use the shared sign symmetries.
        leading: Gröbner leading monomials of the h_i (see above).

    Returns:
        The :class:`SProcedureCertificate`; add its ``constraints`` to the cvxpy problem.
    """
    n = p.nvars
    d = degree if degree is not None else certificate_degree(p, *equalities, *inequalities)
    syms = (
        sign_symmetries(p.exps, *[q.exps for q in (*equalities, *inequalities)]) if symmetry else None
    )
    s0 = p
    lams: list[Poly] = []
    for i, h in enumerate(equalities):
        supp = eq_supports[i] if eq_supports is not None else monomials(n, d - h.degree)
        lam = free_poly(invariant_rows(supp, syms))
        lams.append(lam)
        s0 = s0 - lam * h
    sigmas: list[GramCertificate] = []
    for j, g in enumerate(inequalities):
        b = ineq_bases[j] if ineq_bases is not None else monomials(n, (d - g.degree) // 2)
        sigma, cert = sos_poly(b, syms)
        sigmas.append(cert)
        s0 = s0 - sigma * g
    if basis is None:
        supp = s0.exps if not s0.numeric else s0.exps[np.abs(s0.coef) > 0]
        basis = newton_half_basis(supp)
    basis = drop_divisible(basis, leading)
    return SProcedureCertificate(sos_constraint(s0, basis, syms), lams, sigmas)
