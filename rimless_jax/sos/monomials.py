"""Monomial bases as integer exponent arrays.

A monomial ``x^e = x_1^{e_1} ... x_n^{e_n}`` is stored as its exponent row ``e``; a basis is an
``(k, n)`` int64 array of distinct rows.  Every function returns rows in lexicographic order
(``np.unique`` order), so bases built twice compare equal.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.optimize import linprog  # scipy is a hard dependency of cvxpy

from rimless_jax.sos.types import Exponents

__all__ = [
    "monomials",
    "pair_sums",
    "newton_half_basis",
    "quadratic_form_basis",
    "quadratic_form_support",
]


def _unique_rows(rows: np.ndarray, nvars: int) -> np.ndarray:
    rows = np.asarray(rows, dtype=np.int64).reshape(-1, nvars)
    if rows.shape[0] == 0:
        return rows
    return np.unique(rows, axis=0)


def monomials(nvars: int, degree: int, min_degree: int = 0) -> Exponents:
    """All exponent rows ``e`` in ``nvars`` variables with ``min_degree <= |e| <= degree``.

    There are ``C(n + d, n)`` of them for ``min_degree = 0`` (the vector ``m(x)`` of Thm 2.1.1).

    Arguments:
        nvars: n ≥ 0.
        degree: the largest total degree d (negative: the empty basis).
        min_degree: the smallest total degree.

    Returns:
        The rows, lexicographically sorted.

    Raises:
        ValueError: ``nvars`` < 0.
    """
    if nvars < 0:
        raise ValueError("nvars must be >= 0")
    rows = [
        e
        for e in itertools.product(range(max(degree, -1) + 1), repeat=nvars)
        if min_degree <= sum(e) <= degree
    ]
    return _unique_rows(np.array(rows, dtype=np.int64), nvars)


def pair_sums(a: Exponents, b: Exponents) -> Exponents:
    """All sums ``a_i + b_j``: the support of a product of polynomials with supports a, b.

    Arguments:
        a: exponent rows (k_a, n).
        b: exponent rows (k_b, n).

    Returns:
        The distinct sums, lexicographically sorted.
    """
    a = np.asarray(a, dtype=np.int64)
    b = np.asarray(b, dtype=np.int64)
    n = a.shape[1]
    return _unique_rows((a[:, None, :] + b[None, :, :]).reshape(-1, n), n)


def _in_hull(points: np.ndarray, target: np.ndarray) -> bool:
    """Is ``target`` a convex combination of the rows of ``points``? (a feasibility LP)."""
    k = points.shape[0]
    a_eq = np.vstack([points.T.astype(float), np.ones((1, k))])
    b_eq = np.concatenate([target.astype(float), [1.0]])
    res = linprog(np.zeros(k), A_eq=a_eq, b_eq=b_eq, bounds=(0, None), method="highs")
    return bool(res.status == 0)


def newton_half_basis(support: Exponents) -> Exponents:
    """Gram basis for a polynomial with the given support: integer points of ``½·N(p)``.

    If ``p = Σ q_i²`` then every monomial of every ``q_i`` lies in half the Newton polytope
    ``N(p) = conv(supp p)`` (Reznick 1978), so the basis ``Z(x)`` of ``p = Zᵀ Q Z`` can be
    restricted to those points.  After the hull test, a *diagonal-consistency* pass removes
    ``m`` when ``2m`` is neither in ``supp p`` nor a sum ``m_i + m_j`` of two other basis
    elements: then ``Q_mm = 0`` is forced and, Q being PSD, its whole row vanishes.

    Arguments:
        support: every monomial whose coefficient may be nonzero (a superset is safe).

    Returns:
        The Gram basis Z, lexicographically sorted (empty for an empty support).
    """
    s = np.asarray(support, dtype=np.int64)
    n = s.shape[1]
    s = _unique_rows(s, n)
    if s.shape[0] == 0:
        return np.zeros((0, n), dtype=np.int64)
    deg = s.sum(axis=1)
    lo_e, hi_e = s.min(axis=0), s.max(axis=0)
    cand = [
        np.array(e, dtype=np.int64)
        for e in itertools.product(*[range(lo // 2, hi // 2 + 1) for lo, hi in zip(lo_e, hi_e)])
    ]
    cand = [
        e
        for e in cand
        if (deg.min() + 1) // 2 <= e.sum() <= deg.max() // 2 and np.all(2 * e >= lo_e)
    ]
    basis = [e for e in cand if _in_hull(s, 2 * e)]
    supp = {tuple(r) for r in s}
    changed = True
    while changed:  # diagonal consistency
        changed = False
        sums = {}
        for i, a in enumerate(basis):
            for j in range(i + 1, len(basis)):
                sums[tuple(a + basis[j])] = True
        keep = [e for e in basis if tuple(2 * e) in supp or tuple(2 * e) in sums]
        changed = len(keep) < len(basis)
        basis = keep
    return _unique_rows(np.array(basis, dtype=np.int64), n)


def quadratic_form_basis(nx: int, nz: int, x_degree: int) -> Exponents:
    """Rows of ``z_i · x^a`` (``|a| <= x_degree``) in ``nx + nz`` variables, z last.

    The Gram basis of ``zᵀ P(x) z`` for an SOS matrix ``P`` of degree ``2·x_degree`` (Lemma 2.1.4):
    ``zᵀ P z = (z ⊗ m(x))ᵀ Q (z ⊗ m(x))``.

    Arguments:
        nx: number of x variables.
        nz: number of z variables (the matrix size m).
        x_degree: the largest degree in x (negative: the empty basis).

    Returns:
        The rows z ⊗ m(x), lexicographically sorted.
    """
    if x_degree < 0:
        return np.zeros((0, nx + nz), dtype=np.int64)
    xs = monomials(nx, x_degree)
    zs = np.eye(nz, dtype=np.int64)
    rows = np.hstack([np.repeat(xs, nz, axis=0), np.tile(zs, (len(xs), 1))])
    return _unique_rows(rows, nx + nz)


def quadratic_form_support(nx: int, nz: int, x_degree: int) -> Exponents:
    """Rows of ``z_i z_j · x^a`` (``|a| <= x_degree``): the support of ``zᵀ Λ(x) z`` with Λ free.

    Arguments:
        nx: number of x variables.
        nz: number of z variables (the matrix size m).
        x_degree: the largest degree in x (negative: the empty support).

    Returns:
        The rows, lexicographically sorted.
    """
    if x_degree < 0:
        return np.zeros((0, nx + nz), dtype=np.int64)
    xs = monomials(nx, x_degree)
    zz = monomials(nz, 2, min_degree=2)
    rows = np.hstack([np.repeat(xs, len(zz), axis=0), np.tile(zz, (len(xs), 1))])
    return _unique_rows(rows, nx + nz)
