"""Branch switching at a period doubling: onto the period-2 branch, the fixed points of P∘P.

At a period doubling of a p-cycle (a multiplier of P^p crosses −1 at (y*, λ*), eigenvector v),
the map P^{2p} has the multiplier (−1)² = +1 there: a pitchfork of the fixed points of P^{2p},
whose new branch (the 2p-cycles) leaves (y*, λ*) along (v, 0) (λ is stationary there, λ − λ* ∝
h² at amplitude h). Its first point is the corrector of P^{2p} from û = (y* + h v, λ*) on the
hyperplane (v, 0)ᵀ(u − û) = 0, i.e. at amplitude h along v with λ free; from there the branch
is continued by the same pseudo-arclength engine (:mod:`rimless_jax.continuation.branch`), its
tangent oriented along +v (growing amplitude), within the parent's λ range. Its multipliers are
those of P^{2p} (the 2p-cycle's), and a period doubling on it starts the 4p-branch the same way
(a cascade).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from rimless_jax.continuation.branch import (
    RESIDUAL_TOL,
    Bifurcation,
    BifurcationType,
    Branch,
    _branch,
    _check_controls,
    _continue,
    _engine,
    _step_controls,
)
from rimless_jax.errors import RimlessError
from rimless_jax.model.types import Scalar, SectionState

__all__ = ["continue_period_doubling", "period_doubling_direction"]


def period_doubling_direction(jacobian: np.ndarray) -> np.ndarray:
    """The unit real eigenvector v of the multiplier nearest −1 of F_y + I (F_u = ``jacobian``).

    Arguments:
        jacobian: F_u = [F_y | F_λ] at the period doubling, (n, n + 1).

    Returns:
        v (n,), with its largest entry positive (the sign is a convention: ±v give the same cycle).
    """
    n = jacobian.shape[0]
    mu, V = np.linalg.eig(jacobian[:, :n] + np.eye(n))
    v = V[:, int(np.argmin(np.abs(mu + 1)))]
    v = np.real(v * np.exp(-1j * np.angle(v[np.argmax(np.abs(v))])))
    return v / np.linalg.norm(v)


def continue_period_doubling(
    P: Callable[[SectionState, Scalar], object],
    bifurcation: Bifurcation,
    lam_range: tuple[float, float],
    *,
    param: str = "lambda",
    amplitude: float | None = None,
    ds: float | None = None,
    ds_min: float | None = None,
    ds_max: float | None = None,
    max_points: int = 500,
    locate_tol: float = 1e-9,
    xtol: float = 1e-12,
    ftol: float = RESIDUAL_TOL,
    max_iter: int = 12,
    jacobian: str = "forward",
    theta_dot_index: int = 0,
    shape: tuple[int, ...] | None = None,
) -> Branch:
    """The branch of 2p-cycles born at a located period doubling of a p-cycle branch (module docstring).

    Arguments:
        P: the section map of the parent branch (the one step map, as :func:`continue_branch` takes).
        bifurcation: a ``period_doubling`` of a branch of P (its ``period`` p is the parent's).
        lam_range: the (lower, upper) λ the new branch must stay in (the parent's range).
        param: the name of λ (reported).
        amplitude: h, the distance along v of the first point from y*; default
            1e-3 (1 + max |y*|).
        ds, ds_min, ds_max: arclength steps; defaults L/100, L·1e-7 and L/20 with L the length
            of ``lam_range``.
        max_points, locate_tol, xtol, ftol, max_iter, jacobian, theta_dot_index: as
            :func:`~rimless_jax.continuation.branch.continue_branch`.
        shape: the shape of a section state (default: flat, ``bifurcation.section_state``'s).

    Returns:
        The :class:`~rimless_jax.continuation.branch.Branch` of fixed points of P^{2p}
        (``period`` 2p; ``orbits`` holds the 2p points of the cycle at every point).

    Raises:
        RimlessError: the bifurcation is not a period doubling, its λ is outside ``lam_range``,
            bad step controls, or the corrector from (y* + h v, λ*) finds no walking 2p-cycle
            (it fails, or returns a p-cycle).
    """
    if bifurcation.type != BifurcationType.PERIOD_DOUBLING:
        raise RimlessError(f"continuation: branch switching onto the period-2 branch needs a period_doubling point, "
                           f"got {bifurcation.type}")
    lo, hi = (float(x) for x in lam_range)
    lam = bifurcation.value
    _check_controls(lo, hi, ds, ds_min, ds_max, max_points, locate_tol)
    if not min(lo, hi) <= lam <= max(lo, hi):
        raise RimlessError(f"continuation: the period doubling at {param} = {lam} lies outside the range {lo} to {hi}")
    lo, hi = min(lo, hi), max(lo, hi)
    y_star = np.asarray(bifurcation.section_state, float)
    shape = y_star.shape if shape is None else tuple(shape)
    period = bifurcation.period
    parent = _engine(P, period, shape, jacobian, xtol, ftol, max_iter)
    e_lam = np.append(np.zeros_like(y_star), 1.0)
    at = parent.at_value(np.append(y_star, lam), lam, e_lam)  # F_u at the located point (Newton from it)
    v = period_doubling_direction(at.jacobian)
    h = 1e-3 * (1 + np.max(np.abs(y_star))) if amplitude is None else float(amplitude)
    t0 = np.append(v, 0.0)
    eng = _engine(P, 2 * period, shape, jacobian, xtol, ftol, max_iter)
    first = eng.correct(np.append(y_star + h * v, lam), t0).oriented(t0)
    _check_switched(eng, first, parent, h, param, lam, lo, hi)
    ds, ds_min, ds_max = _step_controls(hi - lo, ds, ds_min, ds_max)
    _check_controls(lo, hi, ds, ds_min, ds_max, max_points, locate_tol)
    points, bifs, end = _continue(eng, first, lo, hi, ds, ds_min, ds_max, max_points, locate_tol)
    return _branch(eng, points, bifs, end, param, theta_dot_index)


def _check_switched(eng, first, parent, h: float, param: str, lam: float, lo: float, hi: float) -> None:
    """The first point is a walking 2p-cycle inside the range (not the p-cycle it started from)."""
    where = f"at the period doubling {param} = {lam:.10g}"
    if not first.walking:
        raise RimlessError(f"continuation: no walking {eng.period}-cycle found {where} (amplitude {h:g}); "
                           "try another amplitude")
    orbit = eng.orbit(first.u)
    y, y_p = orbit[0], orbit[parent.period]
    if np.max(np.abs(y_p - y)) < 0.5 * h:  # P^p(y) = y: the corrector fell back onto the parent branch
        raise RimlessError(f"continuation: the corrector {where} returned a {parent.period}-cycle, not a "
                           f"{eng.period}-cycle (amplitude {h:g}); try a larger amplitude")
    if not lo <= first.u[-1] <= hi:
        raise RimlessError(f"continuation: the {eng.period}-cycle branch {where} leaves the range {lo} to {hi} at once")
