"""The SOS programs of §3.4: (3.8) GII bounds, the GDI bound, and the scalarisation (3.9).

All programs are built once with ``cp.Parameter``s and re-solved (cvxpy DPP caching), so a
101-point Pareto front canonicalises each program once.

Certificates (Lemma 2.1.4 with the matrix S-procedure, Lemma 2.1.2): for a 2×2 polynomial
matrix ``P(x)`` we require ``zᵀPz - Σ_i zᵀΛ_i z · h_i - Σ_j zᵀS_j z · g_j`` SOS with ``h_i`` the
circle constraints, ``g_j`` the workspace inequalities, ``Λ_i`` free, ``S_j`` SOS matrices, all
terms of x-degree ``degree = 4`` (the lowest level that is tight here; level 2 gives ``t = 0``).
Applied to ``sI - M`` and ``M - tI`` this gives ``s >= max_W λ_max(M)`` and ``t <= min_W λ_min(M)``,
hence the certified ``GII = √(t/s) <= inf_W σ_min(J)/σ_max(J)``; applied to ``uI - H`` it gives
``GDI = 1/(1 + u) <= inf_W 1/(1 + σ̄(H))``.

Decision (elbow-out rows).  By default the certificates use the circles and the
non-singularity rows g3, g4 only (``elbow_out=False``).  Rotating the whole arm or mirroring it
leaves the eigenvalues of M and H unchanged, and they depend on the configuration only through
``cos²(θ1-θ2)``, whose whole range ``[0, ε²]`` already occurs inside W; so dropping the
elbow-out rows g1, g2 certifies the *same* bound on a superset of W.  It also restores two sign
symmetries (rotation by π, mirror), which split each 26×26 Gram matrix into blocks 9+4+4+9 and
make each solve much cheaper.  ``elbow_out=True`` keeps g1, g2 (constant matrix multipliers), as
printed in (3.9); the tests check both give the same numbers.  Sampled verification always
uses the full W.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from rimless_jax.manipulator.design import DesignBounds
from rimless_jax.manipulator.kinematics import (
    NX,
    Masses,
    manipulability_poly,
    mass_matrix_entries,
    mass_matrix_poly,
)
from rimless_jax.manipulator.workspace import Workspace
from rimless_jax.sos import Poly, SProcedureCertificate, matrix_s_procedure, solve
from rimless_jax.status import SolveStatus

__all__ = ["DesignProgram", "DesignCertifier", "WeightedSolution", "Certificate", "matrix_bound"]


def _identity() -> list[list[Poly]]:
    one, zero = Poly.constant(1.0, NX), Poly.zero(NX)
    return [[one, zero], [zero, one]]


def _combine(a: float, pa: list[list[Poly]], b: float | cp.Expression, pb: list[list[Poly]]) -> list[list[Poly]]:
    """Entrywise ``a·PA + b·PB`` for 2×2 polynomial matrices (b may be a cvxpy scalar)."""
    return [[pa[i][j] * a + pb[i][j] * b for j in range(2)] for i in range(2)]


def matrix_bound(
    mat: list[list[Poly]], workspace: Workspace, *, degree: int = 4, elbow_out: bool = False
) -> SProcedureCertificate:
    """Certificate that ``mat(x) ⪰ 0`` on W (or on the elbow-free superset, see module doc).

    Arguments:
        mat: a 2×2 polynomial matrix in (x1, y1, x2, y2) (affine cvxpy coefficients allowed).
        workspace: W (eq. 3.5).
        degree: x-degree of the certificate.
        elbow_out: keep the elbow-out rows g1, g2 (constant matrix multipliers).

    Returns:
        The matrix S-procedure certificate (Lemmas 2.1.2, 2.1.4); add its ``constraints``.
    """
    gs = workspace.inequalities()
    if elbow_out:
        ineq_degrees = [0, 0, degree - 2, degree - 2]
    else:
        gs, ineq_degrees = gs[2:], [degree - 2, degree - 2]
    return matrix_s_procedure(
        mat,
        workspace.equalities(),
        gs,
        degree=degree,
        ineq_degrees=ineq_degrees,
        leading=workspace.leading_monomials(),
    )


@dataclass(frozen=True)
class WeightedSolution:
    """Solution of (3.9) at one γ; design fields are None unless ``status.solved``.

    ``s``/``t`` are the tightest bounds for the design only when γ < 1 (at γ = 1 they do not
    enter the objective); :class:`DesignCertifier` gives them for any design. An
    ``optimal_inaccurate`` solve keeps its design, flagged by ``accurate``.
    """

    status: SolveStatus
    gamma: float
    l1: float | None
    l2: float | None
    s: float | None
    t: float | None
    objective: float | None
    seconds: float
    message: str = ""

    @property
    def accurate(self) -> bool:
        """Does Clarabel vouch for the solve (``status.accurate``)?"""
        return self.status.accurate


@dataclass(frozen=True)
class Certificate:
    """Tightest SOS bounds at a fixed design (degree as built); bounds None unless ``status.solved``.

    An ``optimal_inaccurate`` solve keeps its bounds, flagged by ``accurate``: they are then
    approximate, not certified.
    """

    status: SolveStatus
    s: float | None  # >= max_W λ_max(M)
    t: float | None  # <= min_W λ_min(M)
    u: float | None  # >= max_W λ_max(H)
    gii: float | None  # √(t/s)
    gdi: float | None  # 1/(1+u)
    gdi_trace: float | None  # 1/(1 + tr H) <= GDI, by (3.3)
    seconds: float
    residual: float | None = None  # worst Gram residual / negative eigenvalue (solver accuracy)
    message: str = ""

    @property
    def accurate(self) -> bool:
        """Does Clarabel vouch for the solve (``status.accurate``)?"""
        return self.status.accurate


class DesignProgram:
    """The weighted-sum program (3.9), compiled once; γ ∈ [0, 1] is a parameter::

        minimize    γ (c1 a1 + c2 a2) + (1 - γ)(s - t)
        subject to  sI - M(a; x, y) ⪰ 0 on W   (SOS certificate)
                    M(a; x, y) - tI ⪰ 0 on W   (SOS certificate)
                    l_min² <= a_i <= l_max²,  sum_sq_min <= a1 + a2 <= sum_sq_max

    with ``a_i = l_i²`` and ``tr H = c0 + c1 a1 + c2 a2`` (Remark 3.4.1: the trace is the linear
    surrogate of σ̄(H), bracketed by (3.3)).  γ = 0 is (3.8), the best-GII design.
    """

    def __init__(
        self,
        bounds: DesignBounds = DesignBounds(),
        workspace: Workspace = Workspace(),
        masses: Masses = Masses(),
        *,
        degree: int = 4,
        elbow_out: bool = False,
    ) -> None:
        self.bounds, self.workspace, self.masses = bounds, workspace, masses
        self.gamma = cp.Parameter(nonneg=True, name="gamma")
        self.a = cp.Variable(2, name="a")
        self.s = cp.Variable(name="s")
        self.t = cp.Variable(name="t")
        _, c1, c2 = masses.trace_coefficients()
        m = manipulability_poly(self.a[0], self.a[1])
        ident = _identity()
        cert_s = matrix_bound(_combine(-1.0, m, self.s, ident), workspace, degree=degree, elbow_out=elbow_out)
        cert_t = matrix_bound(_combine(1.0, m, -self.t, ident), workspace, degree=degree, elbow_out=elbow_out)
        cons = cert_s.constraints + cert_t.constraints + [
            self.a >= bounds.l_min**2,
            self.a <= bounds.l_max**2,
            cp.sum(self.a) >= bounds.sum_sq_min,
            cp.sum(self.a) <= bounds.sum_sq_max,
        ]
        trace = c1 * self.a[0] + c2 * self.a[1]
        objective = self.gamma * trace + (1 - self.gamma) * (self.s - self.t)
        self.problem = cp.Problem(cp.Minimize(objective), cons)

    def solve(self, gamma: float) -> WeightedSolution:
        """Solve (3.9) at weight ``gamma``; a status, never an exception, for solver outcomes.

        Arguments:
            gamma: the weight γ ∈ [0, 1].

        Returns:
            The :class:`WeightedSolution` (design fields None unless ``status.solved``; an
            inaccurate solve is ``optimal_inaccurate``, never ``optimal``).
        """
        self.gamma.value = float(gamma)
        res = solve(self.problem)
        if not res.solved:
            return WeightedSolution(res.status, gamma, None, None, None, None, None, res.seconds, res.message)
        a = np.clip(np.asarray(self.a.value, dtype=np.float64), 0.0, None)
        return WeightedSolution(
            res.status, gamma, math.sqrt(a[0]), math.sqrt(a[1]),
            float(self.s.value), float(self.t.value), res.value, res.seconds, res.message,
        )


class DesignCertifier:
    """SOS bounds on M's and H's eigenvalues over W at a fixed design (3.8 at fixed α, 3.4).

    Solves ``min s - t + u`` (the three certificates are independent given the design, so this
    gives each bound at its tightest) with ``a_i`` and the entries of H as parameters.
    """

    def __init__(
        self,
        workspace: Workspace = Workspace(),
        masses: Masses = Masses(),
        *,
        degree: int = 4,
        elbow_out: bool = False,
    ) -> None:
        self.workspace, self.masses = workspace, masses
        self.a = cp.Parameter(2, nonneg=True, name="a")
        self.h = cp.Parameter(3, name="h")  # h11, h22, h12 of (3.4)
        self.s, self.t, self.u = cp.Variable(name="s"), cp.Variable(name="t"), cp.Variable(name="u")
        ident = _identity()
        m = manipulability_poly(self.a[0], self.a[1])
        hm = mass_matrix_poly(self.h[0], self.h[1], self.h[2])
        self.certs = [
            matrix_bound(_combine(-1.0, m, self.s, ident), workspace, degree=degree, elbow_out=elbow_out),
            matrix_bound(_combine(1.0, m, -self.t, ident), workspace, degree=degree, elbow_out=elbow_out),
            matrix_bound(_combine(-1.0, hm, self.u, ident), workspace, degree=degree, elbow_out=elbow_out),
        ]
        cons = [c for cert in self.certs for c in cert.constraints]
        self.problem = cp.Problem(cp.Minimize(self.s - self.t + self.u), cons)

    def certify(self, l1: float, l2: float) -> Certificate:
        """Certified bounds at a design (a status, never an exception, for solver outcomes).

        Arguments:
            l1: first link length [m].
            l2: second link length [m].

        Returns:
            The :class:`Certificate`: s ≥ max λ_max(M), t ≤ min λ_min(M) [m²], u ≥ max λ_max(H)
            [kg m²] over W, GII = √(t/s), GDI = 1/(1 + u) (approximate, ``accurate`` False, for
            an ``optimal_inaccurate`` solve).
        """
        t0 = time.perf_counter()
        self.a.value = np.array([l1 * l1, l2 * l2])
        h11, h22, h12 = mass_matrix_entries(l1, l2, self.masses)
        self.h.value = np.array([h11, h22, h12])
        res = solve(self.problem)
        if not res.solved:
            return Certificate(res.status, None, None, None, None, None, None, time.perf_counter() - t0, None,
                               res.message)
        s, t, u = float(self.s.value), float(self.t.value), float(self.u.value)
        residual = 0.0
        for cert in self.certs:
            min_eig, resid = cert.s0.check()
            residual = max(residual, resid, -min_eig)
        gii = math.sqrt(max(t, 0.0) / s) if s > 0 else 0.0
        return Certificate(
            res.status, s, t, u, gii, 1.0 / (1.0 + u), 1.0 / (1.0 + h11 + h22),
            time.perf_counter() - t0, residual, res.message,
        )
