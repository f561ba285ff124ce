"""Sign symmetries and quotient reduction: two ways to shrink Gram matrices.

Sign symmetry (Löfberg 2009).  If every data polynomial is invariant under
``x_i -> (-1)^{s_i} x_i`` for a 0/1 vector ``s`` (i.e. ``s·e`` is even for every monomial ``e``
of its support), averaging any certificate over the group gives an invariant one, and an
invariant ``ZᵀQZ`` has ``Q_ij = 0`` unless ``Z_i`` and ``Z_j`` have the same parity signature
``(s·Z_i mod 2)_s``.  So Q splits into one PSD block per signature class.

Quotient reduction.  With equality constraints whose polynomials form a Gröbner basis with
leading monomials ``L`` (e.g. ``y_i²`` for the circles ``x_i² + y_i² - 1``), a Gram basis
monomial divisible by some ``ℓ ∈ L`` is congruent modulo the ideal to lower standard
monomials, and the difference is absorbed by free multipliers of full degree: such monomials
can be dropped from Z.
"""

from __future__ import annotations

import itertools

import numpy as np

from rimless_jax.sos.types import Exponents, Symmetries

__all__ = ["sign_symmetries", "parity_classes", "invariant_rows", "drop_divisible"]


def sign_symmetries(*supports: Exponents, max_vars: int = 16) -> Symmetries:
    """All nonzero 0/1 vectors ``s`` with ``s·e`` even for every row ``e`` of every support.

    Brute force over ``2^n`` sign patterns (fine for the ≲ 16 variables of small SOS programs).

    Arguments:
        supports: the supports of the data polynomials (all in n variables).
        max_vars: return no symmetry above this many variables.

    Returns:
        An ``(r, n)`` array, empty when there is no symmetry or ``n > max_vars``.
    """
    rows = np.vstack([np.asarray(s, dtype=np.int64) for s in supports if len(s)])
    n = rows.shape[1]
    if n > max_vars:
        return np.zeros((0, n), dtype=np.int64)
    odd = rows % 2
    out = [
        s
        for s in itertools.product((0, 1), repeat=n)
        if any(s) and not np.any((odd @ np.array(s)) % 2)
    ]
    return np.array(out, dtype=np.int64).reshape(-1, n)


def _signature(rows: np.ndarray, syms: np.ndarray) -> np.ndarray:
    return (np.asarray(rows, dtype=np.int64) @ syms.T) % 2


def parity_classes(basis: Exponents, syms: Symmetries | None) -> list[Exponents]:
    """Split a Gram basis into blocks of equal parity signature (one block if no symmetry).

    Arguments:
        basis: the Gram basis Z.
        syms: sign symmetries (None or empty: one block).

    Returns:
        The blocks Z_b, in sorted signature order.
    """
    basis = np.asarray(basis, dtype=np.int64)
    if syms is None or len(syms) == 0 or len(basis) == 0:
        return [basis]
    sig = _signature(basis, syms)
    keys = {tuple(r) for r in sig}
    return [basis[np.all(sig == np.array(k), axis=1)] for k in sorted(keys)]


def invariant_rows(support: Exponents, syms: Symmetries | None) -> Exponents:
    """Rows of ``support`` that are invariant monomials (even for every symmetry).

    Arguments:
        support: monomial rows.
        syms: sign symmetries (None or empty: every row is kept).

    Returns:
        The invariant rows.
    """
    support = np.asarray(support, dtype=np.int64)
    if syms is None or len(syms) == 0 or len(support) == 0:
        return support
    return support[~np.any(_signature(support, syms), axis=1)]


def drop_divisible(basis: Exponents, leading: Exponents | None) -> Exponents:
    """Rows of ``basis`` not divisible by any row of ``leading`` (standard monomials).

    Arguments:
        basis: a Gram basis.
        leading: leading monomials of a Gröbner basis of the equalities (None: keep all).

    Returns:
        The standard monomials of ``basis``.
    """
    basis = np.asarray(basis, dtype=np.int64)
    if leading is None or len(leading) == 0 or len(basis) == 0:
        return basis
    lead = np.asarray(leading, dtype=np.int64).reshape(-1, basis.shape[1])
    divisible = np.any(np.all(basis[:, None, :] >= lead[None, :, :], axis=2), axis=1)
    return basis[~divisible]
