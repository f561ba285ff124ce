"""Sampled verification of the SOS certificates (independent of the polynomial code path).

The metrics are recomputed from the angles with trigonometric J (3.1) and H (3.4) and dense
``eigvalsh`` on a grid over W that includes its boundary (where the extremes lie).  A
certified bound must hold at every sample (``valid``) and be within ``tol`` of the sampled
extreme (``tight``); a loose bound is reported in these fields, never hidden.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from rimless_jax.errors import RimlessError
from rimless_jax.manipulator.kinematics import Masses, manipulability_numeric, mass_matrix_numeric
from rimless_jax.manipulator.program import Certificate
from rimless_jax.manipulator.workspace import Workspace

__all__ = ["SampledMetrics", "Verification", "sampled_metrics", "verify_certificate"]


@dataclass(frozen=True)
class SampledMetrics:
    """Extremes over the samples: eigenvalues of M and H, and GII / GDI (§3.1)."""

    lam_max_m: float
    """max λ_max(M) over the samples [m²]."""
    lam_min_m: float
    """min λ_min(M) [m²]."""
    lam_max_h: float
    """max λ_max(H) [kg m²]."""
    gii: float  # min over samples of σ_min(J)/σ_max(J)
    gdi: float  # 1 / (1 + max over samples of σ̄(H))
    n_samples: int


@dataclass(frozen=True)
class Verification:
    """Certified vs sampled; ``gap_*`` = sampled - certified metric (>= 0 up to solver tolerance)."""

    valid: bool
    tight: bool
    gap_gii: float
    gap_gdi: float
    violation: float  # worst amount by which a sample exceeds a certified eigenvalue bound
    loose: tuple[str, ...]  # names of bounds that are not within tol
    sampled: SampledMetrics


@lru_cache(maxsize=8)
def _checked_grid(workspace: Workspace, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The sample grid, checked once against the constraint polynomials of G."""
    th1, th2 = workspace.sample(n)
    if not np.all(workspace.contains(th1, th2, tol=1e-9)):
        raise RimlessError("workspace samples violate G: Workspace.sample is inconsistent with G")
    th1.setflags(write=False)
    th2.setflags(write=False)
    return th1, th2


def sampled_metrics(
    l1: float, l2: float, masses: Masses = Masses(), workspace: Workspace = Workspace(), n: int = 201
) -> SampledMetrics:
    """GII, GDI and eigenvalue extremes on an ``n × n`` grid of W (checked against G of eq. 3.5).

    Arguments:
        l1: first link length [m].
        l2: second link length [m].
        masses: link masses and inertias (H of eq. 3.4).
        workspace: W.
        n: grid points per axis (the grid includes W's boundary).

    Returns:
        The :class:`SampledMetrics` (M = J Jᵀ of eq. 3.2 and H by dense ``eigvalsh``).

    Raises:
        RimlessError: a sample violates G (``Workspace.sample`` inconsistent with G).
    """
    th1, th2 = _checked_grid(workspace, n)
    m = np.asarray(manipulability_numeric(th1, th2, l1, l2))
    h = np.asarray(mass_matrix_numeric(th1, th2, l1, l2, masses))
    em = np.linalg.eigvalsh(m)
    eh = np.linalg.eigvalsh(h)
    ratio = np.sqrt(np.clip(em[:, 0], 0.0, None) / em[:, 1])
    return SampledMetrics(
        float(em[:, 1].max()), float(em[:, 0].min()), float(eh[:, 1].max()),
        float(ratio.min()), float(1.0 / (1.0 + eh[:, 1].max())), len(th1),
    )


def verify_certificate(
    cert: Certificate,
    l1: float,
    l2: float,
    masses: Masses = Masses(),
    workspace: Workspace = Workspace(),
    *,
    n: int = 201,
    tol: float = 1e-3,
    feas_tol: float = 1e-7,
) -> Verification:
    """Compare a :class:`Certificate` with dense samples of W.

    ``valid``: every sample obeys ``λ_max(M) <= s``, ``λ_min(M) >= t``, ``λ_max(H) <= u`` to
    ``feas_tol`` (interior-point certificates are exact only to solver tolerance).
    ``tight``: the certified GII and GDI are within ``tol`` of the sampled ones.

    Arguments:
        cert: the certified bounds at the design (``status.solved``: ``optimal``, or
            ``optimal_inaccurate``, whose bounds the samples then check all the more).
        l1: first link length [m].
        l2: second link length [m].
        masses: link masses and inertias.
        workspace: W.
        n: grid points per axis.
        tol: largest |sampled − certified| GII or GDI of a tight bound.
        feas_tol: largest violation of a certified eigenvalue bound of a valid certificate.

    Returns:
        The :class:`Verification`.

    Raises:
        RimlessError: the certificate has no bounds (not ``status.solved``), or the samples violate G.
    """
    if not cert.status.solved:
        raise RimlessError(f"cannot verify a certificate with status {cert.status!r}: solve it first")
    sm = sampled_metrics(l1, l2, masses, workspace, n)
    violation = max(sm.lam_max_m - cert.s, cert.t - sm.lam_min_m, sm.lam_max_h - cert.u)
    gap_gii, gap_gdi = sm.gii - cert.gii, sm.gdi - cert.gdi
    loose = tuple(name for name, gap in (("GII", gap_gii), ("GDI", gap_gdi)) if abs(gap) > tol)
    return Verification(violation <= feas_tol, not loose, gap_gii, gap_gdi, violation, loose, sm)
