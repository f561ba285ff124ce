"""Branch switching: onto the period-2 branch at a period doubling, onto the crossing branch at a branch point.

**Period doubling.** At a period doubling of a p-cycle (a multiplier of P^p crosses −1 at (y*, λ*),
eigenvector v), the map P^{2p} has the multiplier (−1)² = +1 there: a pitchfork of the fixed points of P^{2p},
whose new branch (the 2p-cycles) leaves (y*, λ*) along (v, 0) (λ is stationary there, λ − λ* ∝
h² at amplitude h). Its first point is the corrector of P^{2p} from û = (y* + h v, λ*) on the
hyperplane (v, 0)ᵀ(u − û) = 0, i.e. at amplitude h along v with λ free; from there the branch
is continued by the same pseudo-arclength engine (:mod:`rimless_jax.continuation.branch`), its
tangent oriented along +v (growing amplitude), within the parent's λ range. Its multipliers are
those of P^{2p} (the 2p-cycle's), and a period doubling on it starts the 4p-branch the same way
(a cascade).

**Branch point** (a multiplier crosses +1 without a turn of λ: transcritical or pitchfork). At
u* = (y*, λ*) the Jacobian F_u = [F_y | F_λ] of F(u) = P^p(y; λ) − y has rank n − 1: a
two-dimensional null space with orthonormal basis q₁, q₂ and a left null vector ψ (both from the
SVD of F_u). A branch through u* has a tangent τ = a q₁ + b q₂ that solves the *algebraic
bifurcation equation* (Keller 1977; Kuznetsov, "Elements of applied bifurcation theory", §10.2;
AUTO's and BifurcationKit's branch switching)

    c₁₁ a² + 2 c₁₂ a b + c₂₂ b² = 0,    cᵢⱼ = ψᵀ D²F(u*)[qᵢ, qⱼ],

the second derivative by autodiff (forward over forward, or reverse over reverse for a map that
is reverse-mode only). With C = [[c₁₁, c₁₂], [c₁₂, c₂₂]] = λ₋ e₋e₋ᵀ + λ₊ e₊e₊ᵀ, λ₋ < 0 < λ₊ (det C < 0: two distinct
branches cross; det C ≥ 0 is not a simple branch point and is refused), the two roots are
(a, b) ∝ √λ₊ e₋ ± √(−λ₋) e₊. The root closer to the arriving branch's tangent (recorded with the
located point, ``Bifurcation.tangent``: the tangent at the last accepted point before it, so
within O(curvature · Δs) of the true one; branches that cross at less than ~8° are refused) is
that branch; the other is the crossing branch. Its
first point is the corrector from u* + h τ on the hyperplane τᵀ(u − u* − h τ) = 0, then it is
continued like any branch, on one side of u* (``side`` = +1: λ increasing along τ, or growing
y where τ has no λ part, as at a pitchfork; −1: the other half).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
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
    _residual_and_jacobian,
    _split,
    _step_controls,
)
from rimless_jax.errors import RimlessError
from rimless_jax.model.types import Scalar, SectionState

__all__ = ["branch_point_tangents", "continue_branch_point", "continue_period_doubling", "period_doubling_direction"]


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


def branch_point_tangents(jacobian: np.ndarray, second: Callable[[np.ndarray, np.ndarray, np.ndarray], float], *,
                          rank_tol: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """The unit tangents of the two branches through a simple branch point (module docstring).

    Arguments:
        jacobian: F_u = [F_y | F_λ] at the point, (n, n + 1).
        second: (ψ, a, b) ↦ ψᵀ D²F[a, b], the second derivative of F at the point along a and b.
        rank_tol: the n-th singular value of F_u must be at most this times max(1, σ₁), and the
            (n − 1)-th above it (a Jacobian of rank exactly n − 1).

    Returns:
        (τ₁, τ₂), unit vectors in (y, λ) space, (n + 1,) each, in no particular order.

    Raises:
        RimlessError: F_u has full rank (not a branch point to ``rank_tol``), or the algebraic
            bifurcation equation has no two distinct real roots (not a simple branch point).
    """
    J = np.asarray(jacobian, float)
    n = J.shape[0]
    U, sv, Vh = np.linalg.svd(J)
    tol = rank_tol * max(1.0, float(sv[0]))  # relative to the Jacobian's scale
    if not sv[n - 1] <= tol:
        raise RimlessError(f"continuation: not a branch point: F_u has full rank (smallest singular value "
                           f"{sv[n - 1]:.3e} > {tol:g}); locate it to a tighter locate_tol")
    if n >= 2 and not sv[n - 2] > tol:
        raise RimlessError("continuation: not a simple branch point: F_u has rank below n - 1 (a null space of "
                           f"dimension > 2; singular values {sv[n - 2]:.3e}, {sv[n - 1]:.3e})")
    q1, q2, psi = Vh[n - 1], Vh[n], U[:, n - 1]
    c11, c12, c22 = second(psi, q1, q1), second(psi, q1, q2), second(psi, q2, q2)
    lam, E = np.linalg.eigh(np.array([[c11, c12], [c12, c22]]))
    scale = max(abs(lam[0]), abs(lam[1]))
    if not (lam[0] < -1e-9 * scale < 0 < 1e-9 * scale < lam[1]):
        raise RimlessError("continuation: not a simple branch point: the algebraic bifurcation equation "
                           f"has no two distinct real roots (eigenvalues {lam[0]:.3e}, {lam[1]:.3e} of its form)")
    out = []
    for sign in (1.0, -1.0):
        a, b = np.sqrt(lam[1]) * E[:, 0] + sign * np.sqrt(-lam[0]) * E[:, 1]
        t = a * q1 + b * q2
        out.append(t / np.linalg.norm(t))
    return out[0], out[1]


@eqx.filter_jit
def _jacobian_at(P, u, shape, jacobian):
    return _residual_and_jacobian(P, u, shape, jacobian)[1]


@eqx.filter_jit
def _second_derivative(P, u, psi, a, b, shape, jacobian):
    """ψᵀ D²F(u)[a, b] for F(u) = P(y; λ) − y (forward over forward, or reverse over reverse)."""
    def F(v):
        return jnp.ravel(_split(P(v[:-1].reshape(shape), v[-1]))[0]) - v[:-1]

    if jacobian == "forward":
        return psi @ jax.jvp(lambda w: jax.jvp(F, (w,), (a,))[1], (u,), (b,))[1]
    return jax.grad(lambda w: jax.vjp(F, w)[1](psi)[0] @ a)(u) @ b


def continue_branch_point(
    P: Callable[[SectionState, Scalar], object],
    bifurcation: Bifurcation,
    lam_range: tuple[float, float],
    *,
    side: int = 1,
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
    rank_tol: float = 1e-6,
) -> Branch:
    """One half of the branch that crosses a located branch point (module docstring).

    Arguments:
        P: the section map of the branch the point was found on (as :func:`continue_branch` takes).
        bifurcation: a ``branch_point`` of a branch of P (with its recorded ``tangent``).
        lam_range: the (lower, upper) λ the new branch must stay in.
        side: +1 or −1, which half of the crossing branch: +1 towards larger λ, or towards
            growing y (its largest entry) where the crossing branch has no λ part (|τ_λ| ≤ 1e-6,
            a pitchfork).
        param: the name of λ (reported).
        amplitude: h, the first point's distance from the branch point along the new tangent;
            default 1e-3 (1 + max |u*|).
        ds, ds_min, ds_max: arclength steps; defaults L/100, L·1e-7 and L/20 with L the length
            of ``lam_range``.
        max_points, locate_tol, xtol, ftol, max_iter, jacobian, theta_dot_index: as
            :func:`~rimless_jax.continuation.branch.continue_branch`.
        shape: the shape of a section state (default: flat, ``bifurcation.section_state``'s).
        rank_tol: as :func:`branch_point_tangents`.

    Returns:
        The crossing :class:`~rimless_jax.continuation.branch.Branch` (same period as the parent),
        from near the branch point to where it ends.

    Raises:
        RimlessError: not a branch point (or no tangent recorded with it), λ outside ``lam_range``,
            bad ``side`` or step controls, not a simple branch point, or the corrector from
            u* + h τ finds no walking point of the crossing branch.
    """
    if bifurcation.type != BifurcationType.BRANCH_POINT:
        raise RimlessError(f"continuation: switching at a branch point needs a branch_point, got {bifurcation.type}")
    if bifurcation.tangent is None:
        raise RimlessError("continuation: this branch point carries no tangent of its branch (Bifurcation.tangent); "
                           "use one located by continue_branch")
    if side not in (1, -1):
        raise RimlessError(f"continuation: side must be +1 or -1, got {side!r}")
    for name, v in (("amplitude", amplitude), ("rank_tol", rank_tol)):
        if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise RimlessError(f"continuation: {name} must be a finite number > 0, got {v!r}")
    lo, hi = (float(x) for x in lam_range)
    lam = bifurcation.value
    _check_controls(lo, hi, ds, ds_min, ds_max, max_points, locate_tol)
    if not min(lo, hi) <= lam <= max(lo, hi):
        raise RimlessError(f"continuation: the branch point at {param} = {lam} lies outside the range {lo} to {hi}")
    lo, hi = min(lo, hi), max(lo, hi)
    y_star = np.asarray(bifurcation.section_state, float)
    shape = y_star.shape if shape is None else tuple(shape)
    eng = _engine(P, bifurcation.period, shape, jacobian, xtol, ftol, max_iter)
    u = jnp.asarray(np.append(y_star, lam))
    J = np.asarray(_jacobian_at(eng.P, u, shape, jacobian))
    second = lambda psi, a, b: float(_second_derivative(eng.P, u, *(jnp.asarray(v) for v in (psi, a, b)), shape,
                                                        jacobian))
    t_parent = np.asarray(bifurcation.tangent, float)
    t1, t2 = branch_point_tangents(J, second, rank_tol=rank_tol)
    t_new = t2 if abs(t1 @ t_parent) >= abs(t2 @ t_parent) else t1
    if abs(t_new @ t_parent) > 0.99:
        raise RimlessError(f"continuation: at the branch point {param} = {lam:.10g} the two branches are nearly "
                           "tangent; cannot tell them apart")
    # orient by λ, or by the largest y entry where τ has (to round-off and location error) no λ
    # part: a pitchfork, whose t_λ is noise of the order of locate_tol
    lead = -1 if abs(t_new[-1]) > 1e-6 else int(np.argmax(np.abs(t_new[:-1])))
    t0 = side * np.sign(t_new[lead]) * t_new
    h = 1e-3 * (1 + np.max(np.abs(np.asarray(u)))) if amplitude is None else float(amplitude)
    first = eng.correct(np.asarray(u) + h * t0, t0).oriented(t0)
    where = f"at the branch point {param} = {lam:.10g}"
    if not first.walking:
        raise RimlessError(f"continuation: no walking point of the crossing branch found {where} (amplitude {h:g}); "
                           "try another amplitude")
    d = first.u - np.asarray(u)
    if abs(d @ t_parent) >= abs(d @ t_new):
        raise RimlessError(f"continuation: the corrector {where} fell back onto the branch it was found on "
                           f"(amplitude {h:g}); try a smaller amplitude")
    if not lo <= first.u[-1] <= hi:
        raise RimlessError(f"continuation: the crossing branch {where} leaves the range {lo} to {hi} at once")
    ds, ds_min, ds_max = _step_controls(hi - lo, ds, ds_min, ds_max)
    _check_controls(lo, hi, ds, ds_min, ds_max, max_points, locate_tol)
    points, bifs, end = _continue(eng, first, lo, hi, ds, ds_min, ds_max, max_points, locate_tol)
    return _branch(eng, points, bifs, end, param, theta_dot_index)
