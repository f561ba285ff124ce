"""Absorbing Markov chains: mean absorption time, the slowest mode, the quasi-stationary distribution.

A chain on N transient states and one or more absorbing ones is given by its transient block
Q (N × N, Q_ij = P(i → j), rows summing to 1 − r_i with r_i the probability of being absorbed
in one transition). With the fundamental matrix (I − Q)⁻¹ (Kemeny & Snell):

    t = (I − Q)⁻¹ 1          expected transitions until absorption from each state (the
                             absorbing transition counted), E[T] = μ0 · t from a start μ0;
    b = (I − Q)⁻¹ r_c        probability of being absorbed by the cause c (r_c: its one-step
                             probabilities), μ0 · b from μ0.

The slowest mode is the Perron root λ = ρ(Q) (Q ≥ 0, so λ is real and its left eigenvector ν
can be taken ≥ 0): ν Q = λ ν, Σ ν = 1 is the quasi-stationary distribution, the law of the
survivors at long times. Started from ν, absorption comes at a geometric time, P(T > n) = λⁿ,
so E[T] = 1/(1 − λ) exactly; from any other start E[T] = 1/(1 − λ) + O(1) when λ is close to
1 and the other eigenvalues are well inside it (a metastable chain).

The solves are sparse: BiCGSTAB (``scipy.sparse.linalg.bicgstab``; one eigenvalue of Q near 1
and the rest well inside, so it converges in a few dozen iterations where restarted GMRES
stalls) with the residual checked, and a sparse LU (``spsolve``) when it does not reach it;
the Perron pair by ARPACK (``scipy.sparse.linalg.eigs``, largest real part), dense
``numpy.linalg.eig`` for small chains. Nothing is traced: these are host-side numpy/scipy
functions.
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from rimless_jax.errors import RimlessError

__all__ = ["absorption_solve", "check_transient", "interpolation_weights", "perron_mode", "transient_matrix"]

DENSE_EIG_MAX = 256
"""Chains with at most this many transient states get the dense eigensolver (ARPACK needs N ≥ 3
and is slower for small N)."""

SOLVE_RTOL = 1e-10
"""Residual accepted, ‖(I − Q) x − b‖∞ ≤ SOLVE_RTOL ‖b‖∞ max(1, ‖x‖∞), before falling back to sparse LU."""


def transient_matrix(rows, cols, probs, n: int) -> sp.csr_matrix:
    """The transient block Q from its entries (duplicates are summed).

    Arguments:
        rows: from-state indices.
        cols: to-state indices.
        probs: the transition probabilities (≥ 0).
        n: number of transient states.

    Returns:
        Q as an (n, n) CSR matrix.

    Raises:
        RimlessError: a negative or non-finite probability, an index outside 0..n−1, or a row
            summing to more than 1 (+1e-12).
    """
    rows, cols = np.asarray(rows), np.asarray(cols)
    if rows.size and (min(rows.min(), cols.min()) < 0 or max(rows.max(), cols.max()) >= n):
        raise RimlessError(f"transition indices must lie in 0..{n - 1}")
    Q = sp.csr_matrix((np.asarray(probs, dtype=np.float64), (rows, cols)), shape=(n, n))
    Q.sum_duplicates()
    return check_transient(Q)


def check_transient(Q: sp.csr_matrix) -> sp.csr_matrix:
    """Check that Q is a transient block: entries finite and ≥ 0, rows summing to at most 1 (+1e-12).

    Arguments:
        Q: the transient block (CSR).

    Returns:
        Q.

    Raises:
        RimlessError: naming what is wrong.
    """
    if Q.nnz and (not np.all(np.isfinite(Q.data)) or np.min(Q.data) < 0):
        raise RimlessError("transition probabilities must be finite and >= 0")
    if np.max(np.asarray(Q.sum(axis=1)).ravel(), initial=0.0) > 1 + 1e-12:
        raise RimlessError("a row of the transient block sums to more than 1: not a (sub-)stochastic chain")
    return Q


def absorption_solve(Q: sp.spmatrix, b: np.ndarray) -> np.ndarray:
    """x = (I − Q)⁻¹ b: t for b = 1, the absorption probabilities of a cause for b = r_c.

    Arguments:
        Q: the transient block (N × N, sparse or dense), spectral radius < 1.
        b: the right-hand side(s), shape (N,).

    Returns:
        x, shape (N,).

    Raises:
        RimlessError: I − Q is singular (a closed class of transient states: some states are never
            absorbed) or the solution is not finite.
    """
    Q = sp.csr_matrix(Q)
    n = Q.shape[0]
    A = (sp.identity(n, format="csr") - Q).tocsr()
    b = np.asarray(b, dtype=np.float64)
    scale = max(np.max(np.abs(b)), 1e-300)

    def solved(x):
        return np.all(np.isfinite(x)) and np.max(np.abs(A @ x - b)) <= SOLVE_RTOL * scale * max(1.0, np.max(np.abs(x)))

    x, _ = spla.bicgstab(A, b, rtol=1e-2 * SOLVE_RTOL, atol=0.0, maxiter=20 * n)
    if not solved(x):
        with warnings.catch_warnings():  # singular: reported below, as an error naming the cause
            warnings.simplefilter("ignore", spla.MatrixRankWarning)
            try:
                x = spla.spsolve(A.tocsc(), b)
            except RuntimeError:  # SuperLU: exactly singular
                x = np.full(n, np.nan)
    if not solved(x):
        raise RimlessError("I - Q is singular: some transient states are never absorbed (a closed class); "
                           "the mean first passage time is infinite")
    return np.asarray(x)


def perron_mode(Q: sp.spmatrix) -> tuple[float, np.ndarray]:
    """The slowest mode of the transient block: its Perron root λ and the quasi-stationary distribution ν.

    Arguments:
        Q: the transient block (N × N, ≥ 0).

    Returns:
        (λ, ν): λ = ρ(Q) (real, in [0, 1)); ν ≥ 0 with Σ ν = 1 and ν Q = λ ν.
    """
    Q = sp.csr_matrix(Q)
    n = Q.shape[0]
    # the Perron root has the largest real part; a periodic chain (e.g. a birth–death chain) also
    # has −λ, of the same modulus, so "largest modulus" would be ambiguous
    if n <= DENSE_EIG_MAX:
        w, v = np.linalg.eig(Q.T.toarray())
    else:
        w, v = spla.eigs(Q.T.tocsr(), k=1, which="LR", tol=1e-12, maxiter=100_000)
    i = int(np.argmax(np.real(w)))
    nu = np.real(v[:, i] * np.sign(np.sum(np.real(v[:, i]))))  # Perron vector: one sign
    nu = np.clip(nu, 0.0, None)  # round-off below zero
    return float(np.real(w[i])), nu / np.sum(nu)


def interpolation_weights(nodes: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linear (hat-function) interpolation of points onto an ascending node grid.

    A point v in [x_k, x_{k+1}] puts mass 1 − f on node k and f on node k + 1, f = (v − x_k)/(x_{k+1} − x_k):
    mass is conserved and the mean is kept (Σ mass · node = v). Points outside [x_0, x_{n−1}]
    (or non-finite) are flagged.

    Arguments:
        nodes: the ascending grid x_0 < … < x_{n−1} (n ≥ 2).
        values: the points.

    Returns:
        (k, f, inside): the left node's index (clipped to 0..n−2), the fraction f in [0, 1], and
        whether the point lies on the grid.
    """
    nodes = np.asarray(nodes, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    inside = np.isfinite(v) & (v >= nodes[0]) & (v <= nodes[-1])
    k = np.clip(np.searchsorted(nodes, np.where(inside, v, nodes[0]), side="right") - 1, 0, len(nodes) - 2)
    f = np.where(inside, (np.where(inside, v, nodes[0]) - nodes[k]) / (nodes[k + 1] - nodes[k]), 0.0)
    return k, np.clip(f, 0.0, 1.0), inside
