"""SOS matrices (Definition 2, Lemma 2.1.4).

A symmetric polynomial matrix ``P(x)`` (m × m) is an SOS matrix iff the scalar polynomial
``p(x, z) = zᵀ P(x) z`` is SOS in ``(x, z)``; its Gram basis can be taken as ``z ⊗ m(x)``, i.e. the
monomials ``z_i x^a`` (quadratic in z).  On a set ``{h = 0, g >= 0}`` the matrix S-procedure uses
multipliers of the same shape: ``zᵀ Λ_i(x) z`` free for equalities and ``zᵀ S_j(x) z`` with ``S_j``
an SOS matrix for inequalities.  The ``z`` variables are appended after the ``x`` variables.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rimless_jax.sos.gram import GramCertificate, sos_constraint
from rimless_jax.sos.monomials import quadratic_form_basis, quadratic_form_support
from rimless_jax.sos.poly import Poly
from rimless_jax.sos.sprocedure import SProcedureCertificate, certificate_degree, s_procedure
from rimless_jax.sos.types import Exponents

__all__ = ["quadratic_form", "sos_matrix_constraint", "matrix_s_procedure"]

PolyMatrix = Sequence[Sequence[Poly]]


def _check_square(mat: PolyMatrix) -> tuple[int, int]:
    m = len(mat)
    if m == 0 or any(len(row) != m for row in mat):
        raise ValueError("polynomial matrix must be square and non-empty")
    return m, mat[0][0].nvars


def quadratic_form(mat: PolyMatrix) -> Poly:
    """``zᵀ P(x) z`` in ``n + m`` variables (z last); P is symmetrised as ``(P + Pᵀ)/2``.

    Arguments:
        mat: the m × m polynomial matrix P(x) (lists of rows, each entry in n variables).

    Returns:
        The scalar polynomial zᵀ P(x) z.

    Raises:
        ValueError: ``mat`` is not square and non-empty.
    """
    m, n = _check_square(mat)
    z = [Poly.variable(n + i, n + m) for i in range(m)]
    out = Poly.zero(n + m)
    for i in range(m):
        for j in range(m):
            out = out + mat[i][j].embed(n + m) * (z[i] * z[j])
    return out


def _matrix_degree(mat: PolyMatrix, constraints: Sequence[Poly]) -> int:
    entries = [e for row in mat for e in row]
    return certificate_degree(entries[0], *entries[1:], *constraints)


def sos_matrix_constraint(mat: PolyMatrix, degree: int | None = None) -> GramCertificate:
    """Constrain ``P(x)`` to be an SOS matrix (hence ``P(x) ⪰ 0`` for all x), Lemma 2.1.4.

    Arguments:
        mat: the m × m polynomial matrix P(x).
        degree: the x-degree of the certificate (default: the even degree covering P's entries).

    Returns:
        The :class:`~rimless_jax.sos.gram.GramCertificate` of zᵀ P z in the basis z ⊗ m(x).

    Raises:
        ValueError: ``mat`` is not square and non-empty.
    """
    m, n = _check_square(mat)
    d = degree if degree is not None else _matrix_degree(mat, ())
    return sos_constraint(quadratic_form(mat), quadratic_form_basis(n, m, d // 2))


def matrix_s_procedure(
    mat: PolyMatrix,
    equalities: Sequence[Poly] = (),
    inequalities: Sequence[Poly] = (),
    *,
    degree: int | None = None,
    ineq_degrees: Sequence[int] | None = None,
    symmetry: bool = True,
    leading: Exponents | None = None,
) -> SProcedureCertificate:
    """Constrain ``P(x) ⪰ 0`` on ``{h = 0, g >= 0}`` (Lemmas 2.1.2 and 2.1.4 combined).

    Certificate: ``zᵀPz - Σ zᵀΛ_i z · h_i - Σ zᵀS_j z · g_j`` SOS in ``(x, z)`` with ``S_j`` SOS
    matrices; ``degree`` (even) is the x-degree of every term (default: that of ``P`` and the
    constraints).  ``ineq_degrees[j]`` overrides the x-degree of ``S_j`` (default
    ``degree - deg g_j`` rounded down to even).  Raising degrees climbs the hierarchy and can
    only tighten the bound.  ``symmetry`` and ``leading`` (in x variables only) are passed to
    :func:`~rimless_jax.sos.sprocedure.s_procedure`.

    Arguments:
        mat: the m × m polynomial matrix P(x).
        equalities: the h_i(x) of the set.
        inequalities: the g_j(x) of the set.
        degree: the x-degree of every term (even; default from P and the constraints).
        ineq_degrees: x-degree of each S_j.
        symmetry: use the shared sign symmetries (block-diagonal Gram matrices).
        leading: leading monomials (x variables) of a Gröbner basis of the h_i.

    Returns:
        The :class:`~rimless_jax.sos.sprocedure.SProcedureCertificate`; add its ``constraints``
        to the cvxpy problem.

    Raises:
        ValueError: ``mat`` is not square and non-empty.
    """
    m, n = _check_square(mat)
    d = degree if degree is not None else _matrix_degree(mat, [*equalities, *inequalities])
    if ineq_degrees is None:
        ineq_degrees = [d - g.degree for g in inequalities]
    lead = None if leading is None else np.hstack(
        [np.asarray(leading, dtype=np.int64).reshape(-1, n), np.zeros((len(leading), m), np.int64)]
    )
    return s_procedure(
        quadratic_form(mat),
        [h.embed(n + m) for h in equalities],
        [g.embed(n + m) for g in inequalities],
        degree=d + 2,  # the z-part adds degree 2 to every term
        eq_supports=[quadratic_form_support(n, m, d - h.degree) for h in equalities],
        ineq_bases=[quadratic_form_basis(n, m, k // 2) for k in ineq_degrees],
        basis=quadratic_form_basis(n, m, d // 2),
        symmetry=symmetry,
        leading=lead,
    )
