"""Sparse multivariate polynomials whose coefficients may be cvxpy affine expressions.

``Poly(exps, coef)`` is ``p(x) = Σ_k coef[k] · x^{exps[k]}`` in ``n = exps.shape[1]`` variables.
``coef`` is either a float64 numpy vector (a *numeric* polynomial) or a cvxpy expression of
shape ``(k,)`` (a *symbolic* one, e.g. a multiplier with unknown coefficients).  Keeping the
coefficients as one vector (rather than one cvxpy scalar per monomial) makes every operation a
single sparse linear map, which keeps problem construction fast.

Products are only formed when at least one factor is numeric, so every coefficient stays affine
in the decision variables (the SOS programs of §2.1 are linear in the coefficients).
"""

from __future__ import annotations

from collections.abc import Sequence
from numbers import Real

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from rimless_jax.errors import RimlessError
from rimless_jax.sos.types import Coefficients, Exponents, Points

__all__ = ["Poly", "variables"]

Coef = Coefficients | cp.Expression
"""A coefficient vector: numeric (float64) or a cvxpy affine expression of shape (k,)."""


def _is_numeric(c: object) -> bool:
    return not isinstance(c, cp.Expression)


def _apply(mat: sp.spmatrix, coef: Coef) -> Coef:
    """``mat @ coef`` for either coefficient kind."""
    if _is_numeric(coef):
        return np.asarray(mat @ coef, dtype=np.float64)
    return mat @ coef


def _concat(a: Coef, b: Coef) -> Coef:
    if _is_numeric(a) and _is_numeric(b):
        return np.concatenate([a, b])
    return cp.hstack([a, b])


class Poly:
    """A polynomial ``Σ coef_k x^{e_k}``; see the module docstring.

    Rows of ``exps`` are unique and lexicographically sorted after construction (repeated
    monomials are merged by adding their coefficients).

    Arguments:
        exps: (k, n) exponent rows.
        coef: k coefficients: numbers, or a cvxpy expression of shape (k,) (or a scalar for k = 1).

    Raises:
        ValueError: ``exps`` is not 2-D, or the counts of monomials and coefficients differ.
    """

    __slots__ = ("exps", "coef")

    def __init__(self, exps: Exponents, coef: Coef | Sequence[float]):
        exps = np.asarray(exps, dtype=np.int64)
        if exps.ndim != 2:
            raise ValueError("exps must be a 2-D (terms, nvars) array")
        if _is_numeric(coef):
            coef = np.asarray(coef, dtype=np.float64).reshape(-1)
        elif coef.ndim == 0:
            coef = cp.reshape(coef, (1,), order="C")
        if coef.shape[0] != exps.shape[0]:
            raise ValueError(f"{exps.shape[0]} monomials but {coef.shape[0]} coefficients")
        k = exps.shape[0]
        if k:
            uniq, inv = np.unique(exps, axis=0, return_inverse=True)
            inv = inv.reshape(-1)
            if len(uniq) < k or np.any(inv != np.arange(k)):
                merge = sp.csr_matrix((np.ones(k), (inv, np.arange(k))), shape=(len(uniq), k))
                exps, coef = uniq, _apply(merge, coef)
        self.exps = exps
        self.coef = coef

    # ---- constructors -------------------------------------------------------------------
    @classmethod
    def constant(cls, c: float | cp.Expression, nvars: int) -> Poly:
        """The constant polynomial ``c`` in ``nvars`` variables.

        Arguments:
            c: a number or a scalar cvxpy expression.
            nvars: n.

        Returns:
            ``c · x⁰``.
        """
        return cls(np.zeros((1, nvars), dtype=np.int64), c if not _is_numeric(c) else [float(c)])

    @classmethod
    def zero(cls, nvars: int) -> Poly:
        """The zero polynomial (empty support).

        Arguments:
            nvars: n.

        Returns:
            The polynomial with no terms.
        """
        return cls(np.zeros((0, nvars), dtype=np.int64), np.zeros(0))

    @classmethod
    def variable(cls, i: int, nvars: int) -> Poly:
        """The indeterminate ``x_i`` in ``nvars`` variables.

        Arguments:
            i: the variable's index (0-based).
            nvars: n.

        Returns:
            ``x_i`` with coefficient 1.
        """
        e = np.zeros((1, nvars), dtype=np.int64)
        e[0, i] = 1
        return cls(e, [1.0])

    @classmethod
    def from_dict(cls, terms: dict[tuple[int, ...], float], nvars: int) -> Poly:
        """From ``{exponent tuple: coefficient}`` (numeric coefficients).

        Arguments:
            terms: the monomials and their coefficients.
            nvars: n (each tuple has n entries).

        Returns:
            The polynomial (zero for no terms).
        """
        if not terms:
            return cls.zero(nvars)
        return cls(np.array(list(terms.keys()), dtype=np.int64).reshape(-1, nvars), list(terms.values()))

    # ---- properties ---------------------------------------------------------------------
    @property
    def nvars(self) -> int:
        """n, the number of variables."""
        return int(self.exps.shape[1])

    @property
    def numeric(self) -> bool:
        """Are the coefficients numbers (not cvxpy expressions)?"""
        return _is_numeric(self.coef)

    @property
    def degree(self) -> int:
        """Total degree (``-1`` for the zero polynomial with empty support)."""
        return int(self.exps.sum(axis=1).max()) if len(self.exps) else -1

    def to_dict(self) -> dict[tuple[int, ...], float | cp.Expression]:
        """``{exponent tuple: coefficient}``; symbolic coefficients are cvxpy scalars."""
        return {tuple(int(v) for v in e): self.coef[i] for i, e in enumerate(self.exps)}

    def value(self) -> Poly:
        """Numeric copy with cvxpy coefficients replaced by their solved ``.value``.

        Returns:
            ``self`` if numeric, else a numeric ``Poly`` on the same support.

        Raises:
            RimlessError: the coefficients have no value (the problem was not solved).
        """
        if self.numeric:
            return self
        v = self.coef.value
        if v is None:
            raise RimlessError("polynomial coefficients have no value: solve the problem first")
        return Poly(self.exps, np.asarray(v, dtype=np.float64).reshape(-1))

    def align(self, target: Exponents) -> Coef:
        """Coefficient vector on the rows of ``target`` (zeros where absent).

        Arguments:
            target: exponent rows containing the support.

        Returns:
            len(target) coefficients (numeric or cvxpy, as ``coef``).

        Raises:
            ValueError: a monomial of the support is missing from ``target``.
        """
        target = np.asarray(target, dtype=np.int64)
        index = {tuple(r): i for i, r in enumerate(target)}
        try:
            rows = [index[tuple(e)] for e in self.exps]
        except KeyError as err:
            raise ValueError(f"monomial {err.args[0]} missing from the target basis") from None
        sel = sp.csr_matrix(
            (np.ones(len(rows)), (rows, np.arange(len(rows)))), shape=(len(target), len(rows))
        )
        return _apply(sel, self.coef)

    def embed(self, nvars: int, offset: int = 0) -> Poly:
        """The same polynomial viewed in ``nvars`` variables, its own placed from ``offset``.

        Arguments:
            nvars: the new number of variables (≥ offset + self.nvars).
            offset: index of this polynomial's first variable among the new ones.

        Returns:
            The embedded polynomial (same coefficients).
        """
        e = np.zeros((len(self.exps), nvars), dtype=np.int64)
        e[:, offset : offset + self.nvars] = self.exps
        return Poly(e, self.coef)

    def __call__(self, points: Points) -> Coefficients:
        """Evaluate at points (numeric coefficients, or solved cvxpy ones).

        Arguments:
            points: shape ``(N, nvars)``, or ``(nvars,)`` for one point.

        Returns:
            (N,) values, or a scalar for one point.

        Raises:
            RimlessError: symbolic coefficients that have no value yet.
        """
        p = self.value()
        pts = np.asarray(points, dtype=np.float64)
        single = pts.ndim == 1
        pts = pts.reshape(-1, self.nvars)
        vals = np.prod(pts[:, None, :] ** p.exps[None, :, :], axis=2) @ p.coef
        return vals[0] if single else vals

    # ---- arithmetic ---------------------------------------------------------------------
    def _lift(self, other: object) -> Poly:
        if isinstance(other, Poly):
            if other.nvars != self.nvars:
                raise ValueError(f"variable counts differ: {self.nvars} vs {other.nvars}")
            return other
        if isinstance(other, (Real, cp.Expression)):
            return Poly.constant(other, self.nvars)
        return NotImplemented

    def __add__(self, other: object) -> Poly:
        o = self._lift(other)
        if o is NotImplemented:
            return o
        return Poly(np.vstack([self.exps, o.exps]), _concat(self.coef, o.coef))

    __radd__ = __add__

    def __neg__(self) -> Poly:
        return Poly(self.exps, -self.coef)

    def __sub__(self, other: object) -> Poly:
        o = self._lift(other)
        if o is NotImplemented:
            return o
        return self + (-o)

    def __rsub__(self, other: object) -> Poly:
        return (-self) + other

    def __mul__(self, other: object) -> Poly:
        if isinstance(other, Real):
            return Poly(self.exps, self.coef * float(other))
        if isinstance(other, cp.Expression):
            if other.size != 1:
                raise ValueError("only scalar cvxpy expressions can scale a polynomial")
            scale = other if other.shape == () else cp.reshape(other, (), order="C")
            return Poly(self.exps, scale * self.coef)
        if not isinstance(other, Poly):
            return NotImplemented
        o = self._lift(other)
        a, b = (self, o) if self.numeric else (o, self)
        if not a.numeric:
            raise RimlessError(
                "product of two polynomials with decision-variable coefficients is not affine; "
                "fix one factor to numbers"
            )
        n, ka, kb = self.nvars, len(a.exps), len(b.exps)
        exps = (a.exps[:, None, :] + b.exps[None, :, :]).reshape(-1, n)
        if b.numeric:
            return Poly(exps, np.outer(a.coef, b.coef).reshape(-1))
        # coefficient of term (i, j) is a_i * b_j: one sparse (ka*kb x kb) map applied to b
        rows = np.arange(ka * kb)
        cols = np.tile(np.arange(kb), ka)
        vals = np.repeat(a.coef, kb)
        mat = sp.csr_matrix((vals, (rows, cols)), shape=(ka * kb, kb))
        return Poly(exps, mat @ b.coef)

    __rmul__ = __mul__

    def __pow__(self, k: int) -> Poly:
        if not isinstance(k, int) or k < 0:
            raise ValueError("power must be a non-negative int")
        out = Poly.constant(1.0, self.nvars)
        for _ in range(k):
            out = out * self
        return out

    def __repr__(self) -> str:
        kind = "numeric" if self.numeric else "symbolic"
        return f"Poly({len(self.exps)} terms, {self.nvars} vars, degree {self.degree}, {kind})"


def variables(nvars: int) -> list[Poly]:
    """The indeterminates ``x_0, ..., x_{n-1}`` as polynomials.

    Arguments:
        nvars: n.

    Returns:
        ``[Poly.variable(i, n) for i < n]``.
    """
    return [Poly.variable(i, nvars) for i in range(nvars)]
