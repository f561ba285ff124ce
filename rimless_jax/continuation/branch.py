"""Pseudo-arclength continuation of the fixed points of a section map P(y; λ) in one scalar λ.

With u = (y, λ) ∈ Rⁿ⁺¹ a branch of fixed points is the curve F(u) = P(y; λ) − y = 0. From an
accepted point u_k with unit tangent t_k (F_u t_k = 0, F_u = [F_y | F_λ] the n × (n+1)
Jacobian, by ``jax.jacfwd`` or ``jax.jacrev``) one step of length Δs is

    predictor   û = u_k + Δs t_k,
    corrector   Newton on  G(u) = ( F(u),  t_kᵀ (u − û) ) = 0,
                u ← u − [F_u(u); t_kᵀ]⁻¹ G(u)                (the bordered (n+1)² system),
    tangent     [F_u(u_{k+1}); t_kᵀ] τ = e_{n+1},  t_{k+1} = τ/|τ|   (t_{k+1}·t_k > 0: the
                orientation is kept through folds).

Newton stops when its step is below xtol (1 + |u|), or at the **noise floor**: once
max |F| ≤ ftol, a residual that no longer falls (by less than 10 % in one iteration) is the
round-off of P (an integrated map's ~1e-13), so Newton keeps its best iterate and stops instead
of iterating to ``max_iter`` (the point is flagged ``noise_floor``).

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
the computed one is noise near it).

**Walking boundary.** A trial whose step status (the second output of P, or its ``.status``)
says the gait ends (``Status.STALL``, ``BACKWARD``, ``ROLLBACK``: :data:`GAIT_ENDS`), whether
its Newton converged or not (past the stall the closed-form map has fixed points, an
integrated map usually none), ends the branch at the walking boundary (the cycle grazes the
stall). It is located by bisection on the step length s ∈ (0, Δs) from the last point (each
trial the corrector on the hyperplane t_kᵀ(u − u_k) = s) to s within ``locate_tol``; the last
walking trial becomes a point of the branch and the bisection is repeated from it (its own
tangent, over the step it advanced: a tangent predictor that overshoots into the stall before
the branch does would otherwise stop it short, by the curvature times Δs²), until no trial
from the last point walks: that point, within ``locate_tol`` of the stall, is reported as a
bifurcation of type ``walking_boundary``: an end of the branch, not a solver failure (where the
last failing trial did not stall but only failed to converge, the end is "step_too_small").
Before a trial is accepted the tangent's turn is checked as for any step (a fold just before
the stall is taken with shorter steps and located first), and a boundary beyond the range's
end is not reported: the branch ends at the range's end.

Branch switching at a period doubling onto the period-2 branch (fixed points of P∘P) and at a
branch point onto the crossing branch is in :mod:`rimless_jax.continuation.switching`; the engine here continues the fixed points of any
iterate P^k (``Branch.period``).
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
from rimless_jax.status import Status, first_failure, status_name

__all__ = ["GAIT_ENDS", "Bifurcation", "BifurcationType", "Branch", "Iterated", "continue_branch"]

BranchVector = Float[Array, "k"]
"""u = (y, λ): a flattened section state y (n entries) and the parameter λ (k = n + 1)."""
BranchJacobian = Float[Array, "n k"]
"""F_u = [F_y | F_λ] = ∂(P(y; λ) − y)/∂(y, λ) (n × (n + 1))."""
CycleStates = Float[Array, "k *state"]
"""The k section states of a k-cycle, y, P(y), …, P^{k−1}(y), stacked."""

RESIDUAL_TOL = 1e-9
"""Largest max |P(y; λ) − y| of a point accepted on a branch (as ``poincare.solve_limit_cycle``)."""
GAIT_ENDS = frozenset({Status.STALL, Status.BACKWARD, Status.ROLLBACK})
"""Step statuses that end the gait (the wheel stops or rolls back): the walking boundary. Any
other non-walking status (MAX_STEPS, TIMEOUT, NONFINITE, ...) is a failed trial (a shorter step)."""
_GROW, _SHRINK, _FAST = 1.5, 0.5, 3  # Δs ×1.5 after ≤ 3 Newton iterations, ×0.5 after a failure
_MIN_TURN_COS = 0.95  # largest turn of the tangent per step, cos ≈ 18°: no jumping between branches
_LOCATE_MAX = 200  # bisections of one location (a bracket of 1 reaches 1e-9 in 30)
_NOISE_RATIO = 0.9  # at max |F| ≤ ftol, a Newton step that lowers the residual by < 10 %: the noise floor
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
    """Floquet multipliers there (complex), of P^period. At a walking boundary: those of the last
    walking point."""
    period: int = 1
    """The period (in steps) of the branch the point lies on (a period doubling of a period-p
    branch starts a period-2p branch)."""
    tangent: np.ndarray | None = None
    """The branch's unit tangent (y, λ) at its last accepted point before this one (where the
    tangent is defined: at a branch point it is not); branch switching tells the branch it
    arrived on from the crossing one by it. None where not recorded."""


@dataclasses.dataclass(frozen=True)
class Branch:
    """A continued branch of fixed points of P^period (host data, one row per accepted point)."""

    param: str
    """The name of λ."""
    values: np.ndarray
    """λ at every point, (N,)."""
    section_states: np.ndarray
    """y at every point, flattened: (N, n) (for period p > 1, the first point of the p-cycle)."""
    multipliers: np.ndarray
    """Floquet multipliers eig(∂P^p/∂y) of the p-cycle, (N, n) complex."""
    stable: np.ndarray
    """Every |μ| < 1, (N,) bool."""
    tangents: np.ndarray
    """Unit tangents t = d(y, λ)/ds, (N, n+1), oriented from the start towards the end."""
    bifurcations: tuple[Bifurcation, ...]
    """The located special points, in branch order."""
    end: str
    """Why the branch ended: "range" (λ reached the end of its range), "walking_boundary",
    "max_points", or "step_too_small" (the corrector failed at Δs = ds_min)."""
    newton_iterations: np.ndarray
    """Newton iterations of each point's corrector, (N,) int."""
    noise_floor: np.ndarray
    """Each point's Newton stopped at the noise floor of P (the residual ≤ ftol no longer fell),
    not by the step test, (N,) bool."""
    orbits: np.ndarray
    """The p points of the cycle at every branch point, y, P(y), …, P^{p−1}(y): (N, p, n)."""
    period: int = 1
    """The cycle's period in steps p: the branch holds fixed points of P^p."""
    theta_dot_index: int = 0
    """Where θ̇ is in the flattened section state (0 for the reduced model's y = θ̇)."""

    def theta_dot(self, y) -> float:
        """θ̇ [rad/s] of a section state of this branch."""
        return float(np.ravel(y)[self.theta_dot_index])

    def report(self) -> dict:
        """The JSON view: ``param``, ``period_steps`` (p), ``branch`` (rows of ``value``,
        ``theta_dot``, ``multipliers`` as [re, im] pairs, ``stable``, ``newton_iterations``,
        ``noise_floor``, and for p > 1 ``orbit_theta_dot``: θ̇ at the p points), ``bifurcations``
        (``type``, ``value``, ``theta_dot``), ``end``."""
        rows = []
        for k in range(len(self.values)):
            row = {"value": float(self.values[k]), "theta_dot": self.theta_dot(self.section_states[k]),
                   "multipliers": self.multipliers[k], "stable": bool(self.stable[k]),
                   "newton_iterations": int(self.newton_iterations[k]), "noise_floor": bool(self.noise_floor[k])}
            if self.period > 1:
                row["orbit_theta_dot"] = [self.theta_dot(y) for y in self.orbits[k]]
            rows.append(row)
        bifs = [{"type": b.type, "value": b.value, "theta_dot": self.theta_dot(b.section_state)}
                for b in self.bifurcations]
        return {"param": self.param, "period_steps": self.period, "branch": rows, "bifurcations": bifs,
                "end": self.end}


class Corrected(eqx.Module):
    """One corrector solve (traceable result of the compiled step)."""

    u: BranchVector
    """The last Newton iterate (y, λ) (the best one, where Newton stopped at the noise floor)."""
    jacobian: BranchJacobian
    """F_u = [F_y | F_λ] at ``u``."""
    tangent: BranchVector
    """Unit τ with F_u τ = 0, oriented by the corrector's t (t·τ > 0)."""
    converged: Flag
    """max |F(u)| ≤ ftol, the arclength equation holds and everything is finite."""
    noise_floor: Flag
    """Newton stopped at the noise floor (module docstring), not by its step test."""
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


class Iterated(eqx.Module):
    """P^k = P ∘ … ∘ P: k steps of a section map at one λ, with the first failing step's status.

    Its fixed points are the k-cycles of P (and the fixed points of P itself); its multipliers,
    eig(∂P^k/∂y) = eig(Π ∂P/∂y along the cycle), are the cycle's Floquet multipliers.
    """

    map: Callable
    """The section map (y, λ) ↦ y_next or (y_next, status) (as :func:`continue_branch` takes)."""
    steps: int = eqx.field(static=True)
    """k ≥ 1."""

    def __call__(self, y: SectionState, lam: Scalar) -> tuple[SectionState, StatusCode]:
        """k steps from y.

        Arguments:
            y: the section state.
            lam: the parameter λ.

        Returns:
            (P^k(y; λ), the first non-walking step status, or WALKING).
        """
        return self._run(y, lam)[-1]

    def orbit(self, y: SectionState, lam: Scalar) -> CycleStates:
        """The k points y, P(y), …, P^{k−1}(y) of the orbit, stacked.

        Arguments:
            y: the section state.
            lam: the parameter λ.

        Returns:
            An array of shape (k, *y.shape).
        """
        return jnp.stack([y] + [s[0] for s in self._run(y, lam)[:-1]])

    def _run(self, y, lam):
        out, status = [], jnp.asarray(Status.WALKING, jnp.int32)
        for _ in range(self.steps):  # k is static: unrolled
            y, s = _split(self.map(y, lam))
            status = first_failure(status, s)
            out.append((y, status))
        return out


def _residual_and_jacobian(P, u, shape, jacobian):
    def F(v):
        y1, status = _split(P(v[:-1].reshape(shape), v[-1]))
        r = jnp.ravel(y1) - v[:-1]
        return r, (r, status)

    J, (r, status) = (jax.jacfwd if jacobian == "forward" else jax.jacrev)(F, has_aux=True)(u)
    return r, J, status


@eqx.filter_jit
def _correct(P, u_pred: BranchVector, t: BranchVector, xtol, ftol, shape, jacobian, max_iter) -> Corrected:
    """Newton on G(u) = (F(u), t·(u − û)) from û = ``u_pred`` (module docstring), then F_u and τ there.

    Each loop pass evaluates (F, F_u) at the iterate and then steps, or stops (the last step
    was below xtol, the noise floor, a non-finite step, max_iter steps): the point returned is
    one whose F_u is already evaluated, so the program holds one copy of the map's Jacobian
    (half the compile time of a separate evaluation after the loop).
    """
    bordered = lambda J: jnp.concatenate([J, t[None]], axis=0)
    where = lambda c, a, b: jax.tree.map(lambda x, y: jnp.where(c, x, y), a, b)

    def body(c):
        u, k, small, _, _, best, _ = c
        r, J, status = _residual_and_jacobian(P, u, shape, jacobian)
        rn = jnp.max(jnp.abs(r))
        # accepted, no longer falling, and the step test did not stop it: the round-off of P
        floor = ~small & (rn <= ftol) & (rn >= _NOISE_RATIO * best[3])
        here = (u, J, status, rn)
        best = where(rn < best[3], here, best)
        du = jnp.linalg.solve(bordered(J), jnp.append(r, t @ (u - u_pred)))
        ok = jnp.all(jnp.isfinite(du))
        done = small | floor | ~ok | (k >= max_iter)
        small = jnp.max(jnp.abs(du)) <= xtol * (1 + jnp.max(jnp.abs(u)))
        return jnp.where(done, u, u - du), k + 1, small, done, floor, best, where(floor, best, here)

    n = u_pred.size - 1
    blank = (u_pred, jnp.zeros((n, n + 1), u_pred.dtype), jnp.asarray(Status.WALKING, jnp.int32),
             jnp.asarray(jnp.inf, u_pred.dtype))
    init = (u_pred, jnp.asarray(0), jnp.asarray(False), jnp.asarray(False), jnp.asarray(False), blank, blank)
    _, k, _, _, floor, _, (u, J, status, rn) = jax.lax.while_loop(lambda c: ~c[3], body, init)
    tau = jnp.linalg.solve(bordered(J), jnp.zeros_like(u).at[-1].set(1.0))
    tau = tau / jnp.linalg.norm(tau)
    fine = jnp.all(jnp.isfinite(u)) & jnp.all(jnp.isfinite(tau)) & jnp.all(jnp.isfinite(J))
    converged = fine & (rn <= ftol) & (jnp.abs(t @ (u - u_pred)) <= ftol * (1 + jnp.max(jnp.abs(u))))
    return Corrected(u, J, tau, converged, floor, k - 1, status)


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
    noise_floor: bool

    @property
    def walking(self) -> bool:
        """A converged point whose step walks: a point of the branch."""
        return self.good and self.status == Status.WALKING

    @property
    def stalled(self) -> bool:
        """The step at u ends the gait (converged or not): past the walking boundary."""
        return self.status in GAIT_ENDS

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
    """The compiled corrector of one branch (of the map P^period) and the host decisions around it."""

    def __init__(self, P, period, shape, jacobian, xtol, ftol, max_iter):
        self.base = P
        self.period = period
        self.P = P if period == 1 else Iterated(P, period)
        self.shape = shape
        self.args = (xtol, ftol, shape, jacobian, max_iter)

    def correct(self, u_pred, t) -> _Point:
        c = _correct(self.P, jnp.asarray(u_pred, jnp.float64), jnp.asarray(t, jnp.float64), *self.args)
        u, J, tau = np.asarray(c.u), np.asarray(c.jacobian), np.asarray(c.tangent)
        good = bool(c.converged)
        n = u.size - 1
        mu = np.linalg.eigvals(J[:, :n] + np.eye(n)).astype(complex) if good else np.full(n, np.nan + 0j)
        tests = _tests(J, tau, mu) if good else {}
        return _Point(u, J, tau, mu, tests, good, int(c.status), int(c.iterations), bool(c.noise_floor))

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
        tangent is not defined). A trial that does not walk replaces b by the chord's
        midpoint. Returns the end before the switch once |b − a|∞ ≤ ``tol`` (λ to ``tol``).
        """
        for _ in range(_LOCATE_MAX):
            if np.max(np.abs(b.u - a.u)) <= tol:
                break
            chord = (b.u - a.u) / np.linalg.norm(b.u - a.u)
            q = self.correct(0.5 * (a.u + b.u), chord).oriented(a.tangent)
            if q.walking and not beyond(q):
                a = q
            else:
                b = q if q.walking else dataclasses.replace(b, u=0.5 * (a.u + b.u))
        return a

    def to_stall(self, p: _Point, s: float, tol: float) -> tuple[_Point, float, bool]:
        """The last walking trial before the stall on the step from p (the step at s stalls).

        Bisection on the step length: the trial at arclength m ∈ (s_a, s_b) from p (the corrector
        on the hyperplane p.tangentᵀ(u − p.u) = m) replaces s_a if it walks and s_b if not, until
        s_b − s_a ≤ ``tol``.

        Returns:
            (the walking trial at s_a, or p when none walks; s_a; whether the trial at s_b
            stalled, rather than failed to converge while walking).
        """
        a, s_a, s_b, stalled = p, 0.0, s, True
        for _ in range(_LOCATE_MAX):
            if s_b - s_a <= tol:
                break
            m = 0.5 * (s_a + s_b)
            q = self.step(p, m)
            if q.walking:
                a, s_a = q, m
            else:
                s_b, stalled = m, q.stalled
        return a, s_a, stalled

    def orbits(self, U: np.ndarray) -> np.ndarray:
        """The cycle's points at every row of U = [(y, λ)]: (N, period, n)."""
        Y = U[:, :-1]
        if self.period == 1:
            return Y[:, None, :]
        return np.stack([self.orbit(u) for u in U])

    def orbit(self, u: np.ndarray) -> np.ndarray:
        """The cycle's points y, P(y), …, P^{period−1}(y) at u = (y, λ): (period, n) (one
        compiled program for every point: no recompile per branch length)."""
        ys = _orbit(Iterated(self.base, self.period), jnp.asarray(u[:-1].reshape(self.shape)), jnp.asarray(u[-1]))
        return np.asarray(ys).reshape(self.period, -1)


@eqx.filter_jit
def _orbit(P: Iterated, y, lam):
    return P.orbit(y, lam)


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


def _step_controls(unit: float, ds, ds_min, ds_max) -> tuple[float, float, float]:
    """(ds, ds_min, ds_max) with the defaults L/100, L·1e-7 and L/20 of the length L = ``unit``."""
    ds_max = unit / 20 if ds_max is None else ds_max
    ds = min(unit / 100, ds_max) if ds is None else ds
    ds_min = min(unit * 1e-7, ds) if ds_min is None else ds_min
    return ds, ds_min, ds_max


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
        xtol, ftol: Newton stops when its step is below xtol (1 + |u|) or at the noise floor; a
            point is accepted when max |P(y) − y| ≤ ftol.
        max_iter: most Newton iterations per corrector.
        jacobian: "forward" (``jax.jacfwd``: closed-form maps, the θ engine, the time engine with
            ``SolverConfig(autodiff="forward")``) or "reverse" (``jax.jacrev``: a map that is
            reverse-mode only, e.g. the time engine's default ``autodiff="reverse"``).
        theta_dot_index: where θ̇ is in the flattened y (for the report).

    Returns:
        The :class:`Branch` (points, multipliers, stability, tangents, located bifurcations, end).

    Raises:
        RimlessError: a non-finite or empty range, inconsistent step controls, an unknown
            ``jacobian``, or no walking fixed point of P near y0 at lam_start (or a start at a
            fold, where the tangent does not move λ).
    """
    _check_controls(lam_start, lam_stop, ds, ds_min, ds_max, max_points, locate_tol)
    y0 = jnp.asarray(y0, jnp.float64)
    eng = _engine(P, 1, y0.shape, jacobian, xtol, ftol, max_iter)
    u0 = np.append(np.ravel(np.asarray(y0)), lam_start)
    orient = np.zeros_like(u0)
    orient[-1] = 1.0 if lam_stop > lam_start else -1.0
    first = eng.at_value(u0, lam_start, orient)
    _check_start(first, u0, lam_start, param)
    # default steps in λ-lengths at the start's slope: Δs moves λ by |t_λ| Δs
    ds, ds_min, ds_max = _step_controls(abs(lam_stop - lam_start) / abs(first.tangent[-1]), ds, ds_min, ds_max)
    _check_controls(lam_start, lam_stop, ds, ds_min, ds_max, max_points, locate_tol)
    lo, hi = min(lam_start, lam_stop), max(lam_start, lam_stop)
    points, bifs, end = _continue(eng, first, lo, hi, ds, ds_min, ds_max, max_points, locate_tol)
    return _branch(eng, points, bifs, end, param, theta_dot_index)


def _engine(P, period, shape, jacobian, xtol, ftol, max_iter) -> _Engine:
    if jacobian not in ("forward", "reverse"):
        raise RimlessError(f"continuation: jacobian must be 'forward' or 'reverse', got {jacobian!r}")
    return _Engine(P, period, shape, jacobian, xtol, ftol, max_iter)


def _continue(eng: _Engine, first: _Point, lo, hi, ds, ds_min, ds_max, max_points, tol):
    """The stepping loop from ``first`` (module docstring): (points, bifurcations, end).

    A step onto the stall is bisected (``_Engine.to_stall``) and its last walking trial accepted;
    the bisection is then repeated from that point with its own tangent and the step it advanced,
    until no trial from the last point walks (that point is within ``tol`` of the stall: the
    walking boundary). The repetition matters where a predictor near the boundary overshoots into
    the stall while the branch still walks (Newton from a stalled predictor is drawn to a
    spurious fixed point of the stalled map): each round starts closer, and the overshoot, ∝ the
    curvature times the step squared, vanishes.
    """
    points, bifs = [first], []

    def shorter(ds):
        return None if ds <= ds_min else max(_SHRINK * ds, ds_min)

    while len(points) < max_points:
        p = points[-1]
        q = eng.step(p, ds)
        stall = q.stalled
        if stall:  # the step crosses the walking boundary: the last walking trial before it
            q, advanced, stalled = eng.to_stall(p, ds, tol)
            if q is p:  # no step from p walks, down to tol: p is the boundary
                if stalled:
                    return points, [*bifs, _bifurcation(BifurcationType.WALKING_BOUNDARY, p, eng.period)], \
                        "walking_boundary"
                return points, bifs, "step_too_small"
        turned = q.walking and q.tangent @ p.tangent < _MIN_TURN_COS
        if not q.walking or (turned and ds > ds_min):  # a failed step, or a turn (a fold first): shorter steps
            if (ds := shorter(ds)) is None:
                return points, bifs, "step_too_small"
            continue
        if not lo <= q.u[-1] <= hi:  # past the end of the range (walking or at the stall beyond it)
            r = _to_bound(eng, p, q, lo, hi)
            if r.walking:
                return [*points, r], bifs + _located(eng, p, r, tol), "range"
            if (ds := shorter(ds)) is None:
                return points, bifs, "step_too_small"
            continue
        bifs += _located(eng, p, q, tol)
        points.append(q)
        if stall:  # the next round of the boundary's bisection starts here, over the step it advanced
            ds = max(advanced, tol)
        else:
            ds = min(_GROW * ds, ds_max) if q.iterations <= _FAST else ds
    return points, bifs, "max_points"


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


def _bifurcation(kind: BifurcationType, q: _Point, period: int = 1, tangent: np.ndarray | None = None) -> Bifurcation:
    return Bifurcation(kind, float(q.u[-1]), q.u[:-1], q.multipliers, period, tangent)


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
        found.append((float(p.tangent @ (at.u - p.u)), _bifurcation(kind, at, eng.period, p.tangent)))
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


def _branch(eng: _Engine, points, bifs, end, param, theta_dot_index) -> Branch:
    mu = np.stack([p.multipliers for p in points])
    U = np.stack([p.u for p in points])
    return Branch(
        param=param,
        values=U[:, -1],
        section_states=U[:, :-1],
        multipliers=mu,
        stable=np.all(np.abs(mu) < 1, axis=1),
        tangents=np.stack([p.tangent for p in points]),
        bifurcations=tuple(bifs),
        end=end,
        newton_iterations=np.array([p.iterations for p in points]),
        noise_floor=np.array([p.noise_floor for p in points]),
        orbits=eng.orbits(U),
        period=eng.period,
        theta_dot_index=theta_dot_index,
    )
