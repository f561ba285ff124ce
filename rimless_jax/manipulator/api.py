"""Public entry points: single designs (Table 3.3), the Pareto front (Fig. 3.2), GDI vs masses.

Every returned design carries its certified GII/GDI, the sampled ones, their gaps and
``tight``/``valid`` flags (:mod:`rimless_jax.manipulator.verify`), so a loose SOS bound shows up
in the result, and an ``accurate`` flag, so an inaccurate solve (Clarabel's
``optimal_inaccurate``) shows up too.  Infeasible or failed programs raise
:class:`~rimless_jax.errors.RimlessError`.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import jax
import jax.numpy as jnp
import numpy as np

from rimless_jax.errors import RimlessError
from rimless_jax.manipulator.design import DesignBounds
from rimless_jax.manipulator.kinematics import Masses
from rimless_jax.manipulator.program import DesignCertifier, DesignProgram
from rimless_jax.manipulator.verify import verify_certificate
from rimless_jax.manipulator.workspace import Workspace
from rimless_jax.model.paper import THESIS_PARETO_POINTS
from rimless_jax.model.types import Scalar

__all__ = [
    "DesignResult",
    "ParetoFront",
    "Designer",
    "gamma_schedule",
    "optimal_design",
    "pareto_front",
    "table_3_3",
    "gdi_closed_form",
    "gdi_mass_dependence",
    "GDIMassDependence",
]


@dataclass(frozen=True)
class DesignResult:
    """One design: (3.9) at ``gamma``, certified and verified by sampling."""

    gamma: float
    l1: float
    l2: float
    GII: float  # certified lower bound √(t/s)
    GDI: float  # certified lower bound 1/(1+u)
    GDI_trace: float  # 1/(1 + tr H): the weaker bound the design program optimises, by (3.3)
    s: float
    t: float
    u: float
    GII_sampled: float
    GDI_sampled: float
    gap_GII: float  # sampled - certified
    gap_GDI: float
    valid: bool  # no sample beats a certified bound (to 1e-7)
    tight: bool  # |gaps| <= tol
    loose: tuple[str, ...]
    residual: float  # worst Gram residual / negative eigenvalue of the certificates
    seconds: float
    accurate: bool
    """Did Clarabel solve both the design program and the certificate accurately? False when
    either was ``optimal_inaccurate``: the design and GII/GDI are then approximate, not certified."""

    def summary(self) -> dict[str, float]:
        """The design and its certified metrics: {l1 [m], l2 [m], GII, GDI}."""
        return {"l1": self.l1, "l2": self.l2, "GII": self.GII, "GDI": self.GDI}

    def report(self) -> dict[str, object]:
        """``summary()`` plus the sampling verdict and the solver's accuracy, so a loose, invalid or
        inaccurate bound is visible."""
        return {**self.summary(), "valid": self.valid, "tight": self.tight, "loose": list(self.loose),
                "gap_GII": self.gap_GII, "gap_GDI": self.gap_GDI, "accurate": self.accurate}

    def to_dict(self) -> dict[str, object]:
        """Every field as a plain dict."""
        d = asdict(self)
        d["loose"] = list(self.loose)
        return d


@dataclass(frozen=True)
class ParetoFront:
    """The designs of (3.9) over a schedule of weights γ (Fig. 3.2)."""

    gammas: np.ndarray
    """The weights γ ∈ [0, 1]."""
    designs: list[DesignResult]
    """One design per γ."""
    seconds: float
    """Wall time [s]."""

    @property
    def points(self) -> np.ndarray:
        """``(N, 2)`` array of certified ``[GII, GDI]``."""
        return np.array([[d.GII, d.GDI] for d in self.designs])

    def tradeoff_index(self) -> int:
        """The "approximately equal trade-off" design of Fig. 3.2 (our definition).

        The point maximising ``min(GII_n, GDI_n)`` where each metric is normalised to [0, 1]
        between the two extreme designs (the thesis does not say how it picked its square).
        """
        p = self.points
        lo, hi = p.min(axis=0), p.max(axis=0)
        norm = (p - lo) / np.where(hi > lo, hi - lo, 1.0)
        return int(np.argmax(norm.min(axis=1)))


def gamma_schedule(n: int) -> np.ndarray:
    """Weights γ for an ``n``-point front (§3.5): cubic spacing in [0, 0.5], then (0.5, 1].

    ``n - n//5`` points ``0.5 (k/(n_lo-1))³`` and ``n//5`` (at least one) evenly in (0.5, 1];
    both ends 0 and 1 are included.  For n = 101: 81 cubic + 20 linear.

    Arguments:
        n: number of points (≥ 2).

    Returns:
        (n,) ascending weights γ.

    Raises:
        RimlessError: n is not an integer ≥ 2.
    """
    if not isinstance(n, (int, np.integer)) or n < 2:
        raise RimlessError(f"pareto points = {n}: need an integer >= 2 (both extreme designs)")
    n_hi = max(1, n // 5)
    n_lo = n - n_hi
    lo = 0.5 * np.linspace(0.0, 1.0, n_lo) ** 3 if n_lo > 1 else np.zeros(1)
    hi = 0.5 + 0.5 * np.arange(1, n_hi + 1) / n_hi
    return np.concatenate([lo, hi])


class Designer:
    """Holds the compiled programs (3.9) and the certifier; reuse it for many γ.

    Arguments:
        bounds: the design polytope (Table 3.2).
        workspace: W (eq. 3.5).
        masses: link masses and inertias (eq. 3.4).
        degree: x-degree of the SOS certificates (even, ≥ 4 to be tight).
        elbow_out: keep the elbow-out rows g1, g2 in the certificates.
        n_samples: grid points per axis of the sampled verification.
        tol: largest sampled − certified gap of a tight bound.
    """

    def __init__(
        self,
        bounds: DesignBounds = DesignBounds(),
        workspace: Workspace = Workspace(),
        masses: Masses = Masses(),
        *,
        degree: int = 4,
        elbow_out: bool = False,
        n_samples: int = 201,
        tol: float = 1e-3,
    ) -> None:
        self.bounds, self.workspace, self.masses = bounds, workspace, masses
        self.n_samples, self.tol, self.degree = n_samples, tol, degree
        self.program = DesignProgram(bounds, workspace, masses, degree=degree, elbow_out=elbow_out)
        self.certifier = DesignCertifier(workspace, masses, degree=degree, elbow_out=elbow_out)

    def design(self, gamma: float) -> DesignResult:
        """Solve (3.9) at ``gamma``, certify GII/GDI at the design, verify by sampling.

        Arguments:
            gamma: the weight γ ∈ [0, 1] (0: best GII, 3.8; 1: best trace GDI).

        Returns:
            The :class:`DesignResult` (``accurate`` False if either solve was inaccurate).

        Raises:
            RimlessError: γ outside [0, 1], infeasible bounds, a certificate degree too low, or a
                failed solve (no point returned; an inaccurate optimum is flagged, not raised).
        """
        if not (0.0 <= float(gamma) <= 1.0):
            raise RimlessError(f"gamma = {gamma}: must lie in [0, 1]")
        t0 = time.perf_counter()
        sol = self.program.solve(gamma)
        if sol.status == "infeasible" and not self.bounds.consistent():
            raise RimlessError(
                f"design bounds infeasible: no design has {self.bounds.describe()}; "
                "widen DesignBounds.sum_sq_min/sum_sq_max or l_min/l_max"
            )
        if sol.status == "infeasible":  # the bounds admit designs: the certificate is too weak
            raise RimlessError(
                f"SOS design program infeasible at gamma={gamma} although the bounds admit designs: "
                f"the certificate degree {self.degree!r} is too low; use an even degree >= 4"
            )
        if not sol.status.solved:
            raise RimlessError(f"SOS design program failed at gamma={gamma}: {sol.message}")
        cert = self.certifier.certify(sol.l1, sol.l2)
        if not cert.status.solved:
            raise RimlessError(f"SOS certification failed at l1={sol.l1:.5f}, l2={sol.l2:.5f}: {cert.message}")
        ver = verify_certificate(
            cert, sol.l1, sol.l2, self.masses, self.workspace, n=self.n_samples, tol=self.tol
        )
        return DesignResult(
            float(gamma), sol.l1, sol.l2, cert.gii, cert.gdi, cert.gdi_trace, cert.s, cert.t, cert.u,
            ver.sampled.gii, ver.sampled.gdi, ver.gap_gii, ver.gap_gdi, ver.valid, ver.tight,
            ver.loose, float(cert.residual), time.perf_counter() - t0, sol.accurate and cert.accurate,
        )

    def pareto(self, n: int = THESIS_PARETO_POINTS) -> ParetoFront:
        """The front of (3.9) over :func:`gamma_schedule` (``n`` points).

        Arguments:
            n: number of designs.

        Returns:
            The :class:`ParetoFront`.

        Raises:
            RimlessError: a bad ``n`` or a failed design (see :meth:`design`).
        """
        gammas = gamma_schedule(n)
        t0 = time.perf_counter()
        designs = [self.design(g) for g in gammas]
        return ParetoFront(gammas, designs, time.perf_counter() - t0)


def optimal_design(
    gamma: float,
    bounds: DesignBounds = DesignBounds(),
    masses: Masses = Masses(),
    workspace: Workspace = Workspace(),
    **kwargs: object,
) -> DesignResult:
    """One design of (3.9): ``gamma = 0`` is best GII (3.8), ``gamma = 1`` best (trace) GDI.

    Arguments:
        gamma: the weight γ ∈ [0, 1].
        bounds: the design polytope (Table 3.2).
        masses: link masses and inertias.
        workspace: W.
        kwargs: passed to :class:`Designer` (degree, elbow_out, n_samples, tol).

    Returns:
        The :class:`DesignResult`.

    Raises:
        RimlessError: see :meth:`Designer.design`.
    """
    return Designer(bounds, workspace, masses, **kwargs).design(gamma)


def pareto_front(
    n: int = THESIS_PARETO_POINTS,
    bounds: DesignBounds = DesignBounds(),
    masses: Masses = Masses(),
    workspace: Workspace = Workspace(),
    **kwargs: object,
) -> ParetoFront:
    """The ``n``-point Pareto front of Fig. 3.2.

    Arguments:
        n: number of designs (γ from :func:`gamma_schedule`).
        bounds: the design polytope (Table 3.2).
        masses: link masses and inertias.
        workspace: W.
        kwargs: passed to :class:`Designer`.

    Returns:
        The :class:`ParetoFront`.

    Raises:
        RimlessError: a bad ``n`` or a failed design.
    """
    gamma_schedule(n)  # validate before building anything
    return Designer(bounds, workspace, masses, **kwargs).pareto(n)


def table_3_3(designer: Designer | None = None) -> dict[str, DesignResult]:
    """Table 3.3: the two extreme designs.

    Arguments:
        designer: the programs to use (None: a default :class:`Designer`).

    Returns:
        ``{'kinematic': γ = 0 design, 'dynamic': γ = 1 design}``.

    Raises:
        RimlessError: a failed design.
    """
    d = designer or Designer()
    return {"kinematic": d.design(0.0), "dynamic": d.design(1.0)}


def gdi_closed_form(
    l1: Scalar, l2: Scalar, m1: Scalar, m2: Scalar, I1: Scalar, I2: Scalar, eps: float = 0.5
) -> Scalar:
    """Exact GDI of (3.4) on W: ``1/(1 + max_{|c|<=ε} λ_max(H))`` (JAX, differentiable).

    ``λ_max = (h11+h22)/2 + √(((h11-h22)/2)² + (h12 c)²)`` grows with ``c²``, so the worst
    configuration has ``|cos(θ1 - θ2)| = ε``.

    Arguments:
        l1, l2: link lengths [m].
        m1, m2: link masses [kg].
        I1, I2: centroidal inertias [kg m²].
        eps: ε, the bound on |cos(θ1 − θ2)| (Table 3.2).

    Returns:
        GDI = 1/(1 + λ_max), λ_max taken in kg m² (the thesis adds it to 1 as a number).
    """
    m = m1 + 4.0 * m2
    h11 = I1 + 0.25 * m * l1**2
    h22 = I2 + 0.25 * m2 * l2**2
    h12 = 0.5 * m2 * l1 * l2
    lam = 0.5 * (h11 + h22) + jnp.sqrt((0.5 * (h11 - h22)) ** 2 + (h12 * eps) ** 2)
    return 1.0 / (1.0 + lam)


@dataclass(frozen=True)
class GDIMassDependence:
    """GDI of one design and its sensitivity to the masses/inertias (:func:`gdi_mass_dependence`)."""

    GDI: float
    """Exact GDI of (3.4) on W, ``1/(1 + max λ_max(H))``."""
    dGDI_dm1: float
    """∂GDI/∂m1 at the given masses."""
    dGDI_dm2: float
    """∂GDI/∂m2."""
    dGDI_dI1: float
    """∂GDI/∂I1."""
    dGDI_dI2: float
    """∂GDI/∂I2."""


def gdi_mass_dependence(
    l1: float, l2: float, masses: Masses = Masses(), eps: float = 0.5
) -> GDIMassDependence:
    """How GDI depends on the unstated masses/inertias: value and ∂GDI/∂(m1, m2, I1, I2).

    The thesis gives GDI values but not the masses behind them; our defaults (m1 = 1, m2 = 2,
    I1 = I2 = 0) reproduce Table 3.3.  The gradient says how far other choices move GDI.

    Arguments:
        l1, l2: link lengths [m].
        masses: the masses and inertias at which to differentiate.
        eps: ε of Table 3.2 (the workspace bound |cos(θ1 − θ2)| ≤ ε of :func:`gdi_closed_form`).

    Returns:
        :class:`GDIMassDependence`: GDI (:func:`gdi_closed_form`) and its gradient by ``jax.grad``
        (∂GDI/∂m1, ∂GDI/∂m2 [1/kg], ∂GDI/∂I1, ∂GDI/∂I2 [1/(kg m²)]).
    """
    args = jnp.array([masses.m1, masses.m2, masses.I1, masses.I2], dtype=jnp.float64)
    fn = lambda p: gdi_closed_form(l1, l2, p[0], p[1], p[2], p[3], eps)  # noqa: E731
    val, grad = jax.value_and_grad(fn)(args)
    g = [float(v) for v in np.asarray(grad)]
    return GDIMassDependence(float(val), *g)
