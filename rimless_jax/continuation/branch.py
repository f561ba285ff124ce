"""Pseudo-arclength continuation of the fixed points of a section map P(y; λ) in one scalar λ.

With u = (y, λ) ∈ Rⁿ⁺¹ a branch of fixed points is the curve F(u) = P(y; λ) − y = 0. From an
accepted point u_k with unit tangent t_k (F_u t_k = 0, F_u = [F_y | F_λ] the n × (n+1)
Jacobian, by ``jax.jacfwd`` or ``jax.jacrev``) one step of length Δs is

    predictor   û = u_k + Δs t_k,
    corrector   Newton on  G(u) = ( F(u),  t_kᵀ (u − û) ) = 0,
                u ← u − [F_u(u); t_kᵀ]⁻¹ G(u)                (the bordered (n+1)² system),
    tangent     [F_u(u_{k+1}); t_kᵀ] τ = e_{n+1},  t_{k+1} = τ/|τ|   (t_{k+1}·t_k > 0: the
                orientation is kept through folds).

The same compiled corrector with t = e_{n+1} (the λ axis) and û = (y, λ*) is Newton at fixed
λ = λ* (natural parameter): the start, the end of the λ range. Δs grows (×1.5, up to ds_max) after
a corrector that converged in ≤ 3 iterations and is halved after one that failed (down to
ds_min) or turned the tangent by more than ~18°.

Along the branch the Floquet multipliers are μ = eig(∂P/∂y) = eig(F_y + I) and the point is stable
iff every |μ| < 1. Between consecutive points four test functions are watched:

    fold               τ_F  = t_λ (the λ component of the tangent: λ turns),
    branch point       τ_BP = det [F_u; tᵀ] (a multiplier crosses +1 without a turn),
    period doubling    τ_PD = det(F_y + 2I) = Π (μ_i + 1) (a real multiplier crosses −1),
    Neimark–Sacker     τ_NS = Π_{i<j} (μ_i μ_j − 1) (n ≥ 2; a crossing counts only where a
                       complex pair lies on |μ| = 1, else it is a neutral saddle),

and a sign change is located by bisection along the branch: the corrector from the midpoint
of the chord between the bracket's ends, on the hyperplane normal to the chord, replaces the
end on its side, until max |u_b − u_a| ≤ ``locate_tol`` (so λ to ``locate_tol``). A branch point
is located by det F_y = Π (μ_i − 1), which needs no tangent (τ is not defined at the point, and
the computed one is noise near it); the walking boundary by the step status. A map whose step
status (the second output of P, or its ``.status``) is not ``Status.WALKING`` at a corrected
point ends the branch at the **walking boundary** (the cycle grazes the stall), located by the
same bisection and reported as a bifurcation of type ``walking_boundary``: an end of the
branch, not a solver failure.

Out of scope for now: branch switching (onto the other branch at a branch point, onto the
period-2 branch of P∘P at a period doubling) and continuation of the full model's cycles
(a 3-D section map: the engine is generic, the built-in problems are the reduced model's).
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from rimless_jax.errors import RimlessError
from rimless_jax.model.types import Flag, Scalar, SectionState, StatusCode
from rimless_jax.status import Status, status_name

__all__ = ["Bifurcation", "BifurcationType", "Branch", "continue_branch"]

BranchVector = Float[Array, "k"]
"""u = (y, λ): a flattened section state y (n entries) and the parameter λ (k = n + 1)."""
BranchJacobian = Float[Array, "n k"]
"""F_u = [F_y | F_λ] = ∂(P(y; λ) − y)/∂(y, λ) (n × (n + 1))."""

RESIDUAL_TOL = 1e-9
"""Largest max |P(y; λ) − y| of a point accepted on a branch (as ``poincare.solve_limit_cycle``)."""
_GROW, _SHRINK, _FAST = 1.5, 0.5, 3  # Δs ×1.5 after ≤ 3 Newton iterations, ×0.5 after a failure
_MIN_TURN_COS = 0.95  # largest turn of the tangent per step, cos ≈ 18°: no jumping between branches
_LOCATE_MAX = 200  # bisections of one location (a bracket of 1 reaches 1e-9 in 30)
_DET_FY = "det_fy"  # the tangent-free test det F_y = Π (μ_i − 1) that locates a branch point


class BifurcationType(enum.StrEnum):
    """What happens to the branch at a special point (the JSON word is the value)."""

    FOLD = "fold"
    BRANCH_POINT = "branch_point"
    PERIOD_DOUBLING = "period_doubling"
    NEIMARK_SACKER = "neimark_sacker"
    WALKING_BOUNDARY = "walking_boundary"


@dataclasses.dataclass(frozen=True)
class Bifurcation:
    """A located special point of a branch (host data)."""

    type: BifurcationType
    value: float
    """λ at the point, to ``locate_tol``."""
    section_state: np.ndarray
    """y at the point, flattened (n,)."""
    multipliers: np.ndarray
    """Floquet multipliers there (complex). At a walking boundary: those of the last walking point."""


@dataclasses.dataclass(frozen=True)
class Branch:
    """A continued branch of fixed points (host data, one row per accepted point)."""

    param: str
    """The name of λ."""
    values: np.ndarray
    """λ at every point, (N,)."""
    section_states: np.ndarray
    """y at every point, flattened: (N, n)."""
    multipliers: np.ndarray
    """Floquet multipliers eig(∂P/∂y), (N, n) complex."""
    stable: np.ndarray
    """Every |μ| < 1, (N,) bool."""
    tangents: np.ndarray
    """Unit tangents t = d(y, λ)/ds, (N, n+1), oriented from the start towards the end."""
    bifurcations: tuple[Bifurcation, ...]
    """The located special points, in branch order."""
    end: str
    """Why the branch ended: "range" (λ reached the end of its range), "walking_boundary",
    "max_points", or "step_too_small" (the corrector failed at Δs = ds_min)."""
    theta_dot_index: int = 0
    """Where θ̇ is in the flattened section state (0 for the reduced model's y = θ̇)."""

    def theta_dot(self, y) -> float:
        """θ̇ [rad/s] of a section state of this branch."""
        return float(np.ravel(y)[self.theta_dot_index])

    def report(self) -> dict:
        """The JSON view: ``param``, ``branch`` (rows of ``value``, ``theta_dot``, ``multipliers``
        as [re, im] pairs, ``stable``), ``bifurcations`` (``type``, ``value``, ``theta_dot``), ``end``."""
        rows = [{"value": float(v), "theta_dot": self.theta_dot(y), "multipliers": m, "stable": bool(s)}
                for v, y, m, s in zip(self.values, self.section_states, self.multipliers, self.stable)]
        bifs = [{"type": b.type, "value": b.value, "theta_dot": self.theta_dot(b.section_state)}
                for b in self.bifurcations]
        return {"param": self.param, "branch": rows, "bifurcations": bifs, "end": self.end}


class Corrected(eqx.Module):
    """One corrector solve (traceable result of the compiled step)."""

    u: BranchVector
    """The last Newton iterate (y, λ)."""
    jacobian: BranchJacobian
    """F_u = [F_y | F_λ] at ``u``."""
    tangent: BranchVector
    """Unit τ with F_u τ = 0, oriented by the corrector's t (t·τ > 0)."""
    converged: Flag
    """max |F(u)| ≤ ftol, the arclength equation holds and everything is finite (Newton stops
    earlier when its step falls below xtol (1 + |u|))."""
    iterations: Array
    """Newton iterations used."""
    status: StatusCode
    """The map's step status at ``u`` (WALKING where P returns no status)."""


def _split(out):
    """(y_next, status) of P's output: y_next alone, or (y_next, a status code or a record with ``.status``)."""
    if isinstance(out, tuple):
        y1, aux = out
        return y1, jnp.asarray(getattr(aux, "status", aux), jnp.int32)
    return out, jnp.asarray(Status.WALKING, jnp.int32)


def _residual_and_jacobian(P, u, shape, jacobian):
    def F(v):
        y1, status = _split(P(v[:-1].reshape(shape), v[-1]))
        r = jnp.ravel(y1) - v[:-1]
        return r, (r, status)

    J, (r, status) = (jax.jacfwd if jacobian == "forward" else jax.jacrev)(F, has_aux=True)(u)
    return r, J, status


@eqx.filter_jit
def _correct(P, u_pred: BranchVector, t: BranchVector, xtol, ftol, shape, jacobian, max_iter) -> Corrected:
    """Newton on G(u) = (F(u), t·(u − û)) from û = ``u_pred`` (module docstring), then F_u and τ there."""
    bordered = lambda J: jnp.concatenate([J, t[None]], axis=0)

    def body(c):
        u, k, _ = c
        r, J, _ = _residual_and_jacobian(P, u, shape, jacobian)
        du = jnp.linalg.solve(bordered(J), jnp.append(r, t @ (u - u_pred)))
        ok = jnp.all(jnp.isfinite(du))
        small = jnp.max(jnp.abs(du)) <= xtol * (1 + jnp.max(jnp.abs(u)))
        return jnp.where(ok, u - du, u), k + 1, small | ~ok

    u, k, _ = jax.lax.while_loop(lambda c: ~c[2] & (c[1] < max_iter), body, (u_pred, jnp.asarray(0), jnp.asarray(False)))
    r, J, status = _residual_and_jacobian(P, u, shape, jacobian)
    tau = jnp.linalg.solve(bordered(J), jnp.zeros_like(u).at[-1].set(1.0))
    tau = tau / jnp.linalg.norm(tau)
    fine = jnp.all(jnp.isfinite(u)) & jnp.all(jnp.isfinite(tau)) & jnp.all(jnp.isfinite(J))
    converged = fine & (jnp.max(jnp.abs(r)) <= ftol) & (jnp.abs(t @ (u - u_pred)) <= ftol * (1 + jnp.max(jnp.abs(u))))
    return Corrected(u, J, tau, converged, k, status)


@dataclasses.dataclass(frozen=True)
class _Point:
    """An accepted (or trial) point with what the host needs of it."""

    u: np.ndarray
    jacobian: np.ndarray
    tangent: np.ndarray
    multipliers: np.ndarray
    tests: dict
    good: bool
    """The corrector converged (finite, residual ≤ ftol)."""
    status: int
    """The map's step status at u."""
    iterations: int

    @property
    def walking(self) -> bool:
        """A converged point whose step walks: a point of the branch."""
        return self.good and self.status == Status.WALKING

    def oriented(self, t: np.ndarray) -> "_Point":
        """This point with its tangent flipped, if need be, to point along t (tests follow)."""
        if self.tangent @ t >= 0 or not self.good:
            return self
        tau = -self.tangent
        return dataclasses.replace(self, tangent=tau, tests=_tests(self.jacobian, tau, self.multipliers))


def _tests(J: np.ndarray, tangent: np.ndarray, mu: np.ndarray) -> dict:
    """The test functions of the module docstring at one point (host numpy)."""
    n = mu.size
    out = {
        _DET_FY: np.linalg.det(J[:, :n]),
        BifurcationType.FOLD: tangent[-1],
        BifurcationType.BRANCH_POINT: np.linalg.det(np.vstack([J, tangent[None]])),
        BifurcationType.PERIOD_DOUBLING: float(np.real(np.prod(mu + 1))),
    }
    if n >= 2:
        i, j = np.triu_indices(n, 1)
        out[BifurcationType.NEIMARK_SACKER] = float(np.real(np.prod(mu[i] * mu[j] - 1)))
    return out


class _Engine:
    """The compiled corrector of one branch and the host decisions around it."""

    def __init__(self, P, shape, jacobian, xtol, ftol, max_iter):
        self.P = P
        self.args = (xtol, ftol, shape, jacobian, max_iter)

    def correct(self, u_pred, t) -> _Point:
        c = _correct(self.P, jnp.asarray(u_pred, jnp.float64), jnp.asarray(t, jnp.float64), *self.args)
        u, J, tau = np.asarray(c.u), np.asarray(c.jacobian), np.asarray(c.tangent)
        good = bool(c.converged)
        n = u.size - 1
        mu = np.linalg.eigvals(J[:, :n] + np.eye(n)).astype(complex) if good else np.full(n, np.nan + 0j)
        tests = _tests(J, tau, mu) if good else {}
        return _Point(u, J, tau, mu, tests, good, int(c.status), int(c.iterations))

    def step(self, p: _Point, s: float) -> _Point:
        """The corrector from p's predictor at arclength s (tangent oriented by p's)."""
        return self.correct(p.u + s * p.tangent, p.tangent)

    def at_value(self, u_guess, lam: float, t_orient) -> _Point:
        """Newton at fixed λ from y of ``u_guess``; the tangent re-oriented along ``t_orient``."""
        e = np.zeros_like(u_guess)
        e[-1] = 1.0
        return self.correct(np.append(u_guess[:-1], lam), e).oriented(t_orient)

    def locate(self, a: _Point, b: _Point, beyond: Callable[[_Point], bool], tol: float) -> _Point:
        """Bisection along the branch for the switch of ``beyond`` (False at a, True at b).

        Each trial is the corrector from the midpoint of the chord a–b on the hyperplane normal
        to the chord, and replaces the end on its side; the chord's distance from the branch
        shrinks with the bracket (∝ its length squared), so the corrector cannot jump onto a
        crossing branch near a branch point, and no tangent is needed (at a branch point the
        tangent is not defined). A trial that does not converge replaces b by the chord's
        midpoint. Returns the end before the switch once |b − a|∞ ≤ ``tol`` (λ to ``tol``).
        """
        for _ in range(_LOCATE_MAX):
            if np.max(np.abs(b.u - a.u)) <= tol:
                break
            chord = (b.u - a.u) / np.linalg.norm(b.u - a.u)
            q = self.correct(0.5 * (a.u + b.u), chord).oriented(a.tangent)
            if q.good and not beyond(q):
                a = q
            else:
                b = q if q.good else dataclasses.replace(b, u=0.5 * (a.u + b.u))
        return a


def _check_controls(lam_start, lam_stop, ds, ds_min, ds_max, max_points, locate_tol):
    vals = {"lam_start": lam_start, "lam_stop": lam_stop, "ds": ds, "ds_min": ds_min, "ds_max": ds_max,
            "locate_tol": locate_tol}
    for name, v in vals.items():
        if v is not None and not math.isfinite(v):
            raise RimlessError(f"continuation: {name} must be finite, got {v!r}")
    if lam_start == lam_stop:
        raise RimlessError(f"continuation: the parameter range is empty ({lam_start} to {lam_stop})")
    if None not in (ds, ds_min, ds_max) and not 0 < ds_min <= ds <= ds_max:
        raise RimlessError(f"continuation: need 0 < ds_min <= ds <= ds_max, got {ds_min}, {ds}, {ds_max}")
    if not (isinstance(max_points, int) and max_points >= 2):
        raise RimlessError(f"continuation: max_points must be an integer >= 2, got {max_points!r}")
    if not locate_tol > 0:
        raise RimlessError(f"continuation: locate_tol must be > 0, got {locate_tol}")


def continue_branch(
    P: Callable[[SectionState, Scalar], object],
    y0: SectionState,
    lam_start: float,
    lam_stop: float,
    *,
    param: str = "lambda",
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
) -> Branch:
    """Continue the fixed points of P(·; λ) from (y0, λ = lam_start) towards λ = lam_stop.

    Pseudo-arclength continuation with detection and location of folds, branch points, period
    doublings, Neimark–Sacker points and the walking boundary (module docstring for the
    equations). One corrector is compiled per map and reused for every point and bisection.

    Arguments:
        P: (y, λ) ↦ y_next, or ↦ (y_next, status) where status is a ``Status`` code or a record
            with ``.status`` (a ``poincare_map`` StepResult, an ``ExactStep``); JAX-traceable,
            differentiable in (y, λ) in the mode ``jacobian`` names. An equinox Module's array
            leaves are traced (no recompile for new values); a plain function is static.
        y0: a section state near the fixed point at lam_start (any shape; n entries).
        lam_start, lam_stop: the λ range; the branch starts at lam_start heading towards lam_stop
            and ends when λ leaves the closed range (the point at the bound is included).
        param: the name of λ (reported).
        ds, ds_min, ds_max: initial, smallest and largest arclength step in (y, λ); defaults
            L/100, L·1e-7 and L/20 with L = |range|/|t_λ| at the start (the arclength of the
            range if the branch kept its starting slope).
        max_points: most points on the branch.
        locate_tol: the arclength bracket (hence the λ accuracy) of a located special point.
        xtol, ftol: Newton stops when its step is below xtol (1 + |u|); a point is accepted when
            max |P(y) − y| ≤ ftol.
        max_iter: most Newton iterations per corrector.
        jacobian: "forward" (``jax.jacfwd``: closed-form maps, the θ engine) or "reverse"
            (``jax.jacrev``: the time engine's diffrax events).
        theta_dot_index: where θ̇ is in the flattened y (for the report).

    Returns:
        The :class:`Branch` (points, multipliers, stability, tangents, located bifurcations, end).

    Raises:
        RimlessError: a non-finite or empty range, inconsistent step controls, an unknown
            ``jacobian``, or no walking fixed point of P near y0 at lam_start (or a start at a
            fold, where the tangent does not move λ).
    """
    _check_controls(lam_start, lam_stop, ds, ds_min, ds_max, max_points, locate_tol)
    if jacobian not in ("forward", "reverse"):
        raise RimlessError(f"continuation: jacobian must be 'forward' or 'reverse', got {jacobian!r}")
    y0 = jnp.asarray(y0, jnp.float64)
    eng = _Engine(P, y0.shape, jacobian, xtol, ftol, max_iter)
    lo, hi = min(lam_start, lam_stop), max(lam_start, lam_stop)
    u0 = np.append(np.ravel(np.asarray(y0)), lam_start)
    orient = np.zeros_like(u0)
    orient[-1] = 1.0 if lam_stop > lam_start else -1.0
    first = eng.at_value(u0, lam_start, orient)
    _check_start(first, u0, lam_start, param)
    # default steps in λ-lengths at the start's slope: Δs moves λ by |t_λ| Δs
    unit = (hi - lo) / abs(first.tangent[-1])
    ds_max = unit / 20 if ds_max is None else ds_max
    ds = min(unit / 100, ds_max) if ds is None else ds
    ds_min = min(unit * 1e-7, ds) if ds_min is None else ds_min
    _check_controls(lam_start, lam_stop, ds, ds_min, ds_max, max_points, locate_tol)
    points, bifs, end = [first], [], "max_points"
    while len(points) < max_points:
        p = points[-1]
        q = eng.step(p, ds)
        # any converged trial past the range (walking or stalled) is first brought back to its end
        at_bound = q.good and not lo <= q.u[-1] <= hi
        if at_bound:
            q = _to_bound(eng, p, q, lo, hi)
        if q.walking and (at_bound or ds <= ds_min or q.tangent @ p.tangent >= _MIN_TURN_COS):
            bifs += _located(eng, p, q, locate_tol)
            points.append(q)
            if at_bound:
                end = "range"
                break
            ds = min(_GROW * ds, ds_max) if q.iterations <= _FAST else ds
        elif q.good and q.status != Status.WALKING:  # a fixed point past the stall: the branch ends
            last = eng.locate(p, q, lambda r: not r.walking, locate_tol)
            points += [last] if last is not p else []
            bifs.append(_bifurcation(BifurcationType.WALKING_BOUNDARY, last))
            end = "walking_boundary"
            break
        elif ds <= ds_min:  # no step converges; stalled trials there mean the boundary (to ds_min)
            end = "step_too_small" if q.status == Status.WALKING else "walking_boundary"
            bifs += [_bifurcation(BifurcationType.WALKING_BOUNDARY, p)] if end == "walking_boundary" else []
            break
        else:
            ds = max(_SHRINK * ds, ds_min)
    return _branch(points, bifs, end, param, theta_dot_index)


def _check_start(first: _Point, u0, lam: float, param: str) -> None:
    if not first.walking:
        raise RimlessError(
            f"continuation: no walking fixed point of the map near the start y0 = {np.array2string(u0[:-1], precision=6)} "
            f"at {param} = {lam!r} (Newton at fixed {param}: converged {first.good}, step status "
            f"'{status_name(first.status)}', last point {np.array2string(first.u[:-1], precision=6)}); "
            "start at a parameter value with a gait"
        )
    if abs(first.tangent[-1]) < 1e-12:
        raise RimlessError(f"continuation: the start at {param} = {lam!r} is a fold (the branch does not move {param})")


def _to_bound(eng: _Engine, p: _Point, q: _Point, lo: float, hi: float) -> _Point:
    """The point at the end of the λ range that q stepped over: Newton at fixed λ = bound from the
    linear interpolation between p and q (its tangent oriented along p's)."""
    bound = hi if q.u[-1] > hi else lo
    w = (bound - p.u[-1]) / (q.u[-1] - p.u[-1])
    return eng.at_value(p.u + w * (q.u - p.u), bound, p.tangent)


def _bifurcation(kind: BifurcationType, q: _Point) -> Bifurcation:
    return Bifurcation(kind, float(q.u[-1]), q.u[:-1], q.multipliers)


def _located(eng: _Engine, p: _Point, q: _Point, tol: float) -> list[Bifurcation]:
    """Every test function that changes sign between p and q, located (``_Engine.locate``).

    A branch point is detected by the bordered determinant and located by det F_y = Π (μ_i − 1),
    which needs no tangent (the tangent is not defined at the point itself), unless λ also turns
    in the step (at a fold det F_y changes sign too).
    """
    changed = [k for k in BifurcationType if k in p.tests and k in q.tests and (p.tests[k] >= 0) != (q.tests[k] >= 0)]
    found = []
    for kind in changed:
        key = _DET_FY if kind == BifurcationType.BRANCH_POINT and BifurcationType.FOLD not in changed else kind
        sign = p.tests[key] >= 0
        at = eng.locate(p, q, lambda r: (r.tests[key] >= 0) != sign, tol)
        if kind == BifurcationType.NEIMARK_SACKER and not _on_circle_pair(at.multipliers):
            continue  # a neutral saddle (μ_i μ_j = 1 with real μ): no bifurcation
        found.append((float(p.tangent @ (at.u - p.u)), _bifurcation(kind, at)))
    return [b for _, b in sorted(found, key=lambda x: x[0])]


def _on_circle_pair(mu: np.ndarray) -> bool:
    """Did a complex pair cross the unit circle (Neimark–Sacker), rather than a real pair reach
    μ_i μ_j = 1 (a neutral saddle)? Both zero the bialternate test; whichever is closer to it at
    the located point is the cause (no fixed tolerance: a loose ``locate_tol`` leaves |μ| − 1 large)."""
    mu = np.asarray(mu)
    cplx = np.abs(mu.imag) > 1e-9
    if not cplx.any():
        return False
    d_complex = float(np.min(np.abs(np.abs(mu[cplx]) - 1)))
    real = mu[~cplx].real
    d_real = min((abs(a * b - 1) for i, a in enumerate(real) for b in real[i + 1:]), default=np.inf)
    return d_complex <= d_real


def _branch(points, bifs, end, param, theta_dot_index) -> Branch:
    mu = np.stack([p.multipliers for p in points])
    return Branch(
        param=param,
        values=np.array([p.u[-1] for p in points]),
        section_states=np.stack([p.u[:-1] for p in points]),
        multipliers=mu,
        stable=np.all(np.abs(mu) < 1, axis=1),
        tangents=np.stack([p.tangent for p in points]),
        bifurcations=tuple(bifs),
        end=end,
        theta_dot_index=theta_dot_index,
    )


