"""Metastable walking on rough terrain: the mean first passage time to a fall (issue 13).

**Terrain.** The slope of every segment is drawn i.i.d., γ_k ~ N(γ̄, σ²), γ̄ = ``params.slope``
(the slope the controllers are designed on). Step k runs on γ_k until heel-strike and on
γ_{k+1} after it, the post-impact state rotated into the new frame (θ⁺ += γ_{k+1} − γ_k), exactly
as ``control.terrain`` walks a given sequence (``with_slope``, ``simulate.hybrid_step`` with a
``next_system``). A step whose slopes leave the model (``control.terrain.terrain_ok``: |γ| ≥ α,
or a kink γ_{k+1} − γ_k ≤ −α) ends the walk with status ``OFF_TERRAIN``.

**MFPT.** The first passage time is the number of steps completed before the first failing
step (stall, rolling backwards, off the terrain, or a solver failure of the integrated engine);
the mean first passage time (MFPT) is its expectation from the nominal cycle state
(θ = 0, θ̇*(0) of the constant-φ0 gait on γ̄; the full model adds φ = φ0, φ̇ = 0) with γ_0 drawn
like every other slope.

**(a) Markov chain** (:func:`markov_mfpt`, reduced model), on the pair (θ̇_k, γ_k): θ̇ alone is
not Markov, since consecutive steps share a slope (γ_{k+1} sets both the post-impact half of
step k and the pre-impact half of step k+1). Mesh: θ̇ nodes on [−s_max, 0] times slope bins of
equal width in z = (γ − γ̄)/σ (:func:`slope_rule`); transitions from the batched step over every
next slope, hat-interpolated onto the θ̇ nodes; failures and images off the mesh are absorbed.
The integrated engine's steps come in halves: the swing to heel-strike depends on (θ̇_k, γ_k)
only, so it runs once per state and only the impact and the second swing per next slope.
From the transient block Q (``analysis.markov``): MFPT = μ0·(I − Q)⁻¹1 − 1 (the failing step is
the absorbing transition, not a completed step), λ₂ = the Perron root of Q (the chain's second
eigenvalue), the quasi-stationary distribution (QSD) = its left eigenvector, and from the QSD
λ₂/(1 − λ₂) = 1/(1 − λ₂) − 1 completed steps. The mesh is refined (θ̇ nodes × √2, slope bins
halved) until the MFPT changes by less than ``rtol`` (2 %), compared from the third level on.

**(b) Monte Carlo** (:func:`monte_carlo_mfpt`, either model): independent walkers with their own
slopes (a function of the seed, the walker and the step alone), vmapped lanes that each walk
their share of walkers in turn, through ``analysis.batch.batch_apply`` (sharded over the devices).
MFPT = the mean step count ± its standard error; a walker still walking after ``max_steps`` is
*censored* (its count a lower bound): they are counted, and the methods are compared only
without them.

**Engines.** :class:`ClosedFormTerrain` (open loop ``ConstantTorso`` and the DT controller hold
φ over a step, so a step is ``poincare.exact_terrain_step``: exact and cheap);
:class:`IntegratedTerrain` (``simulate.hybrid_step`` across the kink for any system: the CT
controller, the full model under PFL, eq. 11). The controllers are built as the ``roa`` and
``simulate`` commands build them (``control.design_dt``/``design_ct``,
``control.closed_loop.make_reference``/``full_closed_loop``), designed on γ̄ and not told the
terrain.

**Where this lives.** In the analysis layer, beside the regions of attraction
(``analysis.empirical``), because it is a study of the closed loops of the control layer, and
because it runs on ``analysis.batch`` and ``analysis.markov``: a new package of the same rank
could not import them (tests/test_layers.py: imports point strictly down), and the terrain
itself already lives in ``control.terrain``.

Derivation, the choices and the evidence for them: docs/derivations.md#metastability
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp

from rimless_jax.analysis.batch import as_rows, batch_apply
from rimless_jax.analysis.markov import absorption_solve, check_transient, interpolation_weights, perron_mode
from rimless_jax.control.closed_loop import full_closed_loop, make_reference
from rimless_jax.control.nominal import nominal_theta_dot0, resolve_phi0
from rimless_jax.control.terrain import terrain_ok, with_slope
from rimless_jax.errors import RimlessError
from rimless_jax.model import paper
from rimless_jax.model.params import WheelParams
from rimless_jax.model.types import Scalar, State, StatusCode
from rimless_jax.numerics.carries import constant_like
from rimless_jax.poincare.exact import exact_terrain_step
from rimless_jax.simulate.rollout import hybrid_step, post_impact_phase, pre_impact_phase
from rimless_jax.simulate.swing import SolverConfig
from rimless_jax.simulate.systems import ReducedSystem
from rimless_jax.status import Status, first_failure, status_name

__all__ = [
    "CONTROLLERS", "ClosedFormTerrain", "IntegratedTerrain", "MarkovEstimate", "MetastabilityResult", "METHODS",
    "MODELS", "MonteCarloEstimate", "build_engine", "check_request", "markov_mfpt", "metastability",
    "monte_carlo_mfpt", "slope_rule", "terrain_step",
]

CONTROLLERS = ("none", "dt", "ct")
METHODS = ("markov", "montecarlo", "both")
MODELS = ("reduced", "full")

CHUNK = 1 << 14
"""Rows per device call of the chain's transitions and of the walkers (fixed: one compile for
every mesh level and every σ of a sweep)."""

FIRST_HALF_CHUNK = 1 << 11
"""Rows per device call of the integrated chain's first halves: one per (θ̇_i, γ_j), q times fewer
than the transitions (n·q: 1.2e3 … 2.3e4 over the CT chain's meshes; q per speed-bound probe),
so a CHUNK-row program would mostly run padding."""

MIN_LEVELS = 3
"""Mesh levels before the refinement may stop (see the module docstring)."""

REDUCED_CONFIG = SolverConfig()
"""The integrated reduced model (CT): the θ engine. Every step starts on the section rolling
forward, inside its domain; its stall decision is on the minimum of θ̇² (``simulate.theta``).
Accuracy where the CT law saturates (its φ clip puts kinks in θ̈ inside a step, which the θ
engine locates): the next section's θ̇ is off by up to 4.4e-6 rad/s (median 5e-9; 6e-4 before
the kinks were located) against the time engine at 1e-12, with no status changed, and the MFPT
at σ = 3° is 34.673 ± 0.746 against the time engine's 34.776 ± 0.747 on the same terrains, at
0.4 of the time (``python benchmarks/check_ct_terrain_engine.py``, 2026-12-20)."""


FULL_CONFIG = SolverConfig(engine="theta")
"""The full model under PFL: the θ engine (32 Dopri8 steps per phase, no time-engine fallback:
every step starts on the section rolling forward). Why not the time engine (``analysis.empirical.BATCH_CONFIG``, used
here until 2026-12-20): where the CT reference reaches its torso clip its rate φ̇_ref jumps, the PFL
closed loop's vector field is discontinuous there, and the adaptive solver grinds to its step
budget in the sliding mode (status MAX_STEPS, a third of the walks at σ = 2.5°); the fixed θ steps
pass through it. On the same 200 terrains (σ = 2.5°, CT) 175 walkers end at the same step on both
engines, the MFPT is 26.7 ± 1.8 (199 STALL, 1 NONFINITE; 24.8 ± 1.7 before the kinks were located)
against the time engine's 24.2 ± 1.6 (137 STALL, 63 MAX_STEPS), in 21 s instead of 74 s
(``python benchmarks/check_ct_terrain_engine.py --full``, 2026-12-20)."""


class ClosedFormTerrain(eqx.Module):
    """One reduced-model terrain step in closed form, for policies that hold φ over a step.

    φ is the policy's value at the section (``ConstantTorso``, ``DTTorso``: ``policy(x,
    policy.at_section(x))``); the step is ``poincare.exact_terrain_step``.
    """

    params: WheelParams
    """The wheel (its slope is replaced per step)."""
    policy: eqx.Module
    """A torso-angle policy that holds φ over the step."""

    theta_dot_index = 1

    def __call__(self, x: State, slope: Scalar, next_slope: Scalar) -> tuple[State, StatusCode]:
        """Step from the section on slope γ_k to the section on γ_{k+1}.

        Arguments:
            x: the reduced state (0, θ̇) on the section [rad, rad/s].
            slope: γ_k [rad].
            next_slope: γ_{k+1} [rad].

        Returns:
            ((0, θ̇ at the next section), status).
        """
        phi = self.policy(x, self.policy.at_section(x))
        p = eqx.tree_at(lambda w: w.slope, self.params, jnp.asarray(slope, jnp.float64))
        thd1, status = exact_terrain_step(x[1], phi, p, next_slope)
        return jnp.stack([jnp.zeros_like(thd1), thd1]), status


class IntegratedTerrain(eqx.Module):
    """One terrain step of any system: ``simulate.hybrid_step`` on ``with_slope(system, γ_k)`` with
    ``next_system = with_slope(system, γ_{k+1})`` (``control.terrain``), whole (``__call__``: the
    walkers) or in halves (:meth:`pre_impact`, :meth:`post_impact`: the chain)."""

    system: eqx.Module
    """A ``ReducedSystem`` or ``FullSystem`` (policy included)."""
    config: SolverConfig = eqx.field(static=True, default=REDUCED_CONFIG)

    @property
    def theta_dot_index(self) -> int:
        """Index of θ̇ in the state."""
        return self.system.theta_dot_index

    def __call__(self, x: State, slope: Scalar, next_slope: Scalar) -> tuple[State, StatusCode]:
        """Step from the section on slope γ_k to the section on γ_{k+1}.

        Arguments:
            x: the state on the section, in γ_k's frame.
            slope: γ_k [rad].
            next_slope: γ_{k+1} [rad].

        Returns:
            (the state at the next section in γ_{k+1}'s frame, status).
        """
        r = hybrid_step(with_slope(self.system, slope), x, self.config, with_slope(self.system, next_slope))
        return r.x_end, r.status

    def pre_impact(self, x: State, slope: Scalar) -> tuple[State, StatusCode]:
        """The step's first half, on γ_k (``simulate.pre_impact_phase``).

        Arguments:
            x: the state on the section, in γ_k's frame.
            slope: γ_k [rad].

        Returns:
            (the pre-impact state x⁻ at θ = −α, the half's status).
        """
        r = pre_impact_phase(with_slope(self.system, slope), x, self.config)
        return r.x_end, r.status

    def post_impact(self, x: State, x_pre: State, pre_status: StatusCode, slope: Scalar,
                    next_slope: Scalar) -> tuple[State, StatusCode]:
        """The step's second half, onto γ_{k+1} (``simulate.post_impact_phase``): after
        :meth:`pre_impact` it is ``__call__`` (tested), with the first half run once per (x, γ_k).

        Arguments:
            x: the step's start state (as given to :meth:`pre_impact`).
            x_pre: :meth:`pre_impact`'s x⁻.
            pre_status: :meth:`pre_impact`'s status.
            slope: γ_k [rad].
            next_slope: γ_{k+1} [rad].

        Returns:
            (the state at the next section in γ_{k+1}'s frame, the step's status: the first failure).
        """
        _, r = post_impact_phase(with_slope(self.system, slope), x, x_pre, pre_status, self.config,
                                 with_slope(self.system, next_slope))
        return r.x_end, first_failure(pre_status, r.status)


def terrain_step(engine, x: State, slope: Scalar, next_slope: Scalar, alpha: Scalar) -> tuple[State, StatusCode]:
    """``engine``'s step, with status ``OFF_TERRAIN`` where the slopes leave the model (``terrain_ok``)."""
    x1, status = engine(x, slope, next_slope)
    return x1, _on_terrain(status, slope, next_slope, alpha)


def _on_terrain(status, slope, next_slope, alpha):
    return jnp.where(terrain_ok(slope, next_slope, alpha), status, Status.OFF_TERRAIN).astype(jnp.int32)


Z_MAX = 5.0
"""The slope bins cover z = (γ − γ̄)/σ in [−Z_MAX, Z_MAX] in equal widths, plus one bin for each tail
(probability 2.9e-7 each)."""


def slope_rule(sigma: float, mean: float, dz: float) -> tuple[np.ndarray, np.ndarray]:
    """The chain's slope discretisation of N(mean, σ²): equal-width bins in z, variance matched.

    Bins [−∞, −Z_MAX], [−Z_MAX, −Z_MAX + dz], …, [Z_MAX, ∞] in z = (γ − mean)/σ, with probabilities
    P_j = Φ(b_j) − Φ(a_j) and representatives at the conditional means z̄_j = (φ(a_j) − φ(b_j))/P_j,
    all scaled by c = (Σ P_j z̄_j²)^(−1/2) so that the discrete law has the mean and the variance of
    N(mean, σ²) exactly (the conditional means alone lose the within-bin variance, O(dz²), which
    biases the MFPT upwards; matched, the MFPT converges faster). Unlike a Gauss–Hermite rule,
    whose few tail nodes carry the rare falls, every bin has width dz out to Z_MAX.

    Arguments:
        sigma: σ [rad].
        mean: the mean slope [rad].
        dz: bin width in z (2 Z_MAX / dz an integer).

    Returns:
        (slopes γ̄ + σ c z̄_j [rad], probabilities P_j summing to 1).
    """
    from scipy.special import ndtr

    inner = np.linspace(-Z_MAX, Z_MAX, int(round(2 * Z_MAX / dz)) + 1)
    a, b = np.concatenate([[-np.inf], inner]), np.concatenate([inner, [np.inf]])
    P = np.where(a >= 0, ndtr(-a) - ndtr(-b), ndtr(b) - ndtr(a))  # no cancellation in the upper tail
    pdf = lambda x: np.exp(-0.5 * np.where(np.isfinite(x), x, 0.0) ** 2) * np.isfinite(x) / math.sqrt(2 * math.pi)
    z = (pdf(a) - pdf(b)) / P
    z = z / math.sqrt(np.sum(P * z**2))
    return mean + sigma * z, P / P.sum()


def _map_row(row, engine, alpha):
    """(θ̇, γ_k, γ_{k+1}) ↦ (θ̇ at the next section, status) for the chain's transitions."""
    x = jnp.stack([jnp.zeros_like(row[0]), row[0]])
    x1, status = terrain_step(engine, x, row[1], row[2], alpha)
    return x1[1], status


def _pre_row(row, engine):
    """(θ̇, γ_k) ↦ (x⁻, status) of the step's first half (a split engine: ``IntegratedTerrain``)."""
    return engine.pre_impact(jnp.stack([jnp.zeros_like(row[0]), row[0]]), row[1])


def _post_row(row, engine, alpha):
    """(θ̇, γ_k, γ_{k+1}, x⁻..., status of the first half) ↦ (θ̇ at the next section, status)."""
    x = jnp.stack([jnp.zeros_like(row[0]), row[0]])
    x1, status = engine.post_impact(x, row[3:-1], row[-1].astype(jnp.int32), row[1], row[2])
    return x1[1], _on_terrain(status, row[1], row[2], alpha)


def _split(engine) -> bool:
    """Whether the engine's step comes in halves (``pre_impact``/``post_impact``): the integrated
    one, whose first half the chain then runs once per (θ̇_i, γ_j), not once per next slope too."""
    return hasattr(engine, "pre_impact")


def _first_halves(engine, thd, g0, batch_kw):
    """(x⁻, status) of the first half for each (θ̇, γ_k) row (broadcast columns)."""
    return batch_apply(_pre_row, as_rows(thd, g0), (engine,), chunk_size=FIRST_HALF_CHUNK, pad_to_chunk=True,
                       **batch_kw)


def _images(engine, thd, g0, g1, alpha, batch_kw, halves=None):
    """The steps (θ̇, γ_k, γ_{k+1}) ↦ (θ̇', status) (broadcast columns). A split engine runs the
    first half once per distinct (θ̇, γ_k), or takes it from ``halves`` (x⁻ rows, statuses)."""
    cols = as_rows(thd, g0, g1)
    if not _split(engine):
        return batch_apply(_map_row, cols, (engine, jnp.asarray(alpha)), chunk_size=CHUNK, pad_to_chunk=True, **batch_kw)
    if halves is None:
        pairs, inverse = np.unique(cols[:, :2], axis=0, return_inverse=True)
        x_pre, st_pre = _first_halves(engine, pairs[:, 0], pairs[:, 1], batch_kw)
        halves = (x_pre[inverse.ravel()], st_pre[inverse.ravel()])
    rows = np.column_stack([cols, halves[0], halves[1]])
    return batch_apply(_post_row, rows, (engine, jnp.asarray(alpha)), chunk_size=CHUNK, pad_to_chunk=True, **batch_kw)


def _speed_bound(engine, nodes, speed0, alpha, batch_kw) -> float:
    """s_max: a speed whose images over every slope pair are slower (a mesh [−s_max, 0] nothing leaves from its end)."""
    s = 1.25 * speed0
    for _ in range(40):
        G0, G1 = np.meshgrid(nodes, nodes, indexing="ij")
        v, st = _images(engine, -s, G0, G1, alpha, batch_kw)
        fastest = float(np.max(-v[st == Status.WALKING], initial=0.0))
        if fastest <= s:
            return s
        s = max(1.25 * s, 1.05 * fastest)
    raise RimlessError(f"no mesh bound on theta_dot: the images keep speeding up (above {s:.3g} rad/s); "
                       "sigma is too large for this gait")


@dataclass(frozen=True)
class ChainLevel:
    """One mesh of the refinement."""

    n_theta_dot: int
    """θ̇ nodes."""
    n_slopes: int
    """Slope bins (:func:`slope_rule`)."""
    dz: float
    """Their width in z = (γ − γ̄)/σ."""
    mfpt_steps: float
    """MFPT from the nominal start [steps]."""
    mfpt_eigen_steps: float
    """λ₂/(1 − λ₂) [steps]."""

    @property
    def mesh_size(self) -> int:
        """Transient states n_θ̇ × n_slopes."""
        return self.n_theta_dot * self.n_slopes

    def report(self) -> dict:
        """The level's numbers."""
        return {"n_theta_dot": self.n_theta_dot, "n_slopes": self.n_slopes, "slope_bin_width": self.dz,
                "mesh_size": self.mesh_size,
                "mfpt_steps": self.mfpt_steps, "mfpt_eigen_steps": self.mfpt_eigen_steps}


@dataclass(frozen=True)
class MarkovEstimate:
    """The chain's answer on the finest mesh (:func:`markov_mfpt`)."""

    mfpt_steps: float
    """MFPT from the nominal start, μ0·(I − Q)⁻¹1 − 1 [steps]."""
    mfpt_eigen_steps: float
    """Completed steps from the QSD, λ₂/(1 − λ₂) = 1/(1 − λ₂) − 1 [steps]."""
    lambda2: float
    """Perron root of the transient block (the chain's second eigenvalue) [1]."""
    n_theta_dot: int
    """θ̇ nodes of the finest mesh."""
    n_slopes: int
    """Slope nodes of the finest mesh."""
    theta_dot_range: tuple[float, float]
    """[−s_max, 0]: the θ̇ mesh [rad/s]."""
    exit_probability: float
    """Probability, from the start, that the walk ends by leaving the mesh (not a fall) [1]."""
    mesh_change: float
    """|MFPT − MFPT of the previous mesh| / MFPT on the last refinement [1] (inf with one level)."""
    converged: bool
    """At least MIN_LEVELS levels ran and the last refinement changed the MFPT by less than the tolerance."""
    mesh_changes: list[float]
    """|ΔMFPT|/MFPT of every refinement, coarsest first [1]."""
    levels: list[ChainLevel]
    """Every mesh of the refinement, coarsest first."""
    qsd_theta_dot: np.ndarray
    """The θ̇ nodes [rad/s]."""
    qsd_density: np.ndarray
    """The QSD's θ̇ marginal as a density on the nodes [1/(rad/s)] (sums to 1/h, h the node spacing)."""
    seconds: float
    """Wall time [s]."""

    @property
    def mesh_size(self) -> int:
        """Transient states of the finest mesh."""
        return self.n_theta_dot * self.n_slopes


def _chain(engine, n: int, dz: float, sigma: float, mean: float, start: float, alpha: float, batch_kw):
    """The chain on n θ̇ nodes × the slope bins of width dz: (level, λ₂, QSD marginal, nodes, exit probability).

    State (x_i, γ_j) has index i q + j; its row holds 2 entries per next slope γ_l (the two hat
    nodes of the image), so Q is assembled directly in CSR form from blocks of transitions
    (memory: one block's images at a time, not all n q² of them).
    """
    gam, w = slope_rule(sigma, mean, dz)
    q = len(gam)
    s_max = _speed_bound(engine, gam, abs(start), alpha, batch_kw)
    nodes = np.linspace(-s_max, 0.0, n)
    N = n * q
    data, cols = np.zeros((N, 2 * q)), np.zeros((N, 2 * q), np.int32)
    r_exit = np.zeros(N)
    # an integrated step's first half depends on (x_i, γ_j) only: once per state, not per γ_l
    first = _first_halves(engine, nodes[:, None], gam[None, :], batch_kw) if _split(engine) else None
    for a in range(0, N * q, 4 * CHUNK):  # the transitions (i, j, l) in row order, in blocks
        idx = np.arange(a, min(a + 4 * CHUNK, N * q))
        row, L = idx // q, idx % q
        halves = None if first is None else (first[0][row], first[1][row])
        v, st = _images(engine, nodes[row // q], gam[row % q], gam[L], alpha, batch_kw, halves)
        k, f, inside = interpolation_weights(nodes, v)
        walk = st == Status.WALKING
        p = w[L] * (walk & inside)
        data[row, 2 * L], data[row, 2 * L + 1] = p * (1 - f), p * f
        cols[row, 2 * L], cols[row, 2 * L + 1] = k * q + L, (k + 1) * q + L
        r_exit += np.bincount(row, weights=w[L] * (walk & ~inside), minlength=N)
    Q = sp.csr_matrix((data.ravel(), cols.ravel(), np.arange(0, 2 * q * N + 1, 2 * q)), shape=(N, N))
    del data, cols
    Q.eliminate_zeros()
    check_transient(Q)
    k0, f0, _ = interpolation_weights(nodes, np.array([start]))
    mu0 = np.zeros((n, q))
    mu0[k0[0]] += (1 - f0[0]) * w  # the start θ̇* on its two nodes, γ_0 drawn like every slope
    mu0[k0[0] + 1] += f0[0] * w
    mu0 = mu0.ravel()
    mfpt = float(mu0 @ absorption_solve(Q, np.ones(N))) - 1.0
    exit_p = float(mu0 @ absorption_solve(Q, r_exit)) if np.any(r_exit) else 0.0
    lam, nu = perron_mode(Q)
    level = ChainLevel(n, q, dz, mfpt, lam / (1 - lam) if lam < 1 else math.inf)
    return level, lam, nu.reshape(n, q).sum(axis=1) / (nodes[1] - nodes[0]), nodes, exit_p


def markov_mfpt(engine, sigma: float, mean: float, start: float, alpha: float, *, n_theta_dot: int = 100,
                dz: float = 1.0, max_levels: int = 5, rtol: float = 0.02, **batch_kw) -> MarkovEstimate:
    """MFPT, λ₂ and the QSD from the Markov chain on (θ̇, slope), refining the mesh (module docstring, (a)).

    Level i has round(n_theta_dot · 2^(i/2)) θ̇ nodes and slope bins of width dz / 2^i
    (:func:`slope_rule`); the refinement stops at the first level from :data:`MIN_LEVELS` on whose
    MFPT differs from the previous level's by less than ``rtol``.

    Arguments:
        engine: a reduced-model :class:`ClosedFormTerrain` or :class:`IntegratedTerrain`.
        sigma: σ of the slopes [rad].
        mean: γ̄ [rad].
        start: θ̇ of the start on the section [rad/s].
        alpha: α [rad] (the terrain rule).
        n_theta_dot: θ̇ nodes of the coarsest mesh.
        dz: slope bin width of the coarsest mesh, in units of σ (2 Z_MAX / dz an integer).
        max_levels: most meshes.
        rtol: stop when a refinement (from level MIN_LEVELS on) changes the MFPT by less than this fraction.
        batch_kw: passed to ``batch_apply`` (mesh, progress).

    Returns:
        The :class:`MarkovEstimate` of the finest mesh (``converged`` False if ``max_levels`` ran out).

    Raises:
        RimlessError: the engine is not a reduced model, or a chain never absorbs (infinite MFPT).
    """
    if engine.theta_dot_index != 1:
        raise RimlessError("the Markov chain is on the reduced model's section state; use --method montecarlo "
                           "for the full model")
    t0 = time.perf_counter()
    levels, changes = [], []
    for i in range(int(max_levels)):
        level, lam, qsd, nodes, exit_p = _chain(engine, round(int(n_theta_dot) * 2 ** (i / 2)), float(dz) / 2**i,
                                                sigma, mean, start, alpha, batch_kw)
        levels.append(level)
        if i:
            changes.append(abs(level.mfpt_steps - levels[-2].mfpt_steps) / max(abs(level.mfpt_steps), 1e-300))
        if i >= MIN_LEVELS - 1 and changes[-1] < rtol:
            break
    change = changes[-1] if changes else math.inf
    return MarkovEstimate(
        mfpt_steps=level.mfpt_steps, mfpt_eigen_steps=level.mfpt_eigen_steps, lambda2=lam,
        n_theta_dot=level.n_theta_dot, n_slopes=level.n_slopes, theta_dot_range=(float(nodes[0]), 0.0),
        exit_probability=exit_p, mesh_change=change, converged=bool(len(levels) >= MIN_LEVELS and change < rtol),
        mesh_changes=changes, levels=levels,
        qsd_theta_dot=nodes, qsd_density=qsd, seconds=time.perf_counter() - t0,
    )


@dataclass(frozen=True)
class MonteCarloEstimate:
    """Direct simulation of independent walkers (:func:`monte_carlo_mfpt`)."""

    mfpt_steps: float
    """Mean number of completed steps [steps] (a lower bound when walkers are censored)."""
    stderr: float
    """Its standard error, sample std/√walkers [steps]."""
    walkers: int
    """Walkers."""
    max_steps: int
    """Steps after which a walker still walking is stopped (censored)."""
    censored: int
    """Walkers still walking after ``max_steps``."""
    failures: list[tuple[str, int]]
    """(status name, walkers) of every way the walks ended (``walking``: censored)."""
    seed: int
    """Seed of the slopes (``jax.random.PRNGKey``)."""
    seconds: float
    """Wall time [s]."""
    first_passage: np.ndarray
    """Steps completed by each walker, in walker order (``max_steps`` for the censored)."""


LANES = 4096
"""Most walkers run side by side (vmapped lanes); each lane walks its share of the walkers one
after another, so a lane's work is a sum of many first passage times and the lanes finish
together (one long walk does not hold up a whole batch)."""

WALKERS_PER_LANE = 16
"""Fewest walkers a lane walks by default: with 16 in turn the slowest of a few thousand lanes
takes about 1.5 times the mean (with one, ln(lanes) times the MFPT)."""


def _walker_slope(key, mean, sigma, walker, k):
    """γ_k of walker ``walker``: a function of (seed, walker, k) alone (not of the lanes or devices)."""
    z = jax.random.normal(jax.random.fold_in(jax.random.fold_in(key, walker), k), dtype=jnp.float64)
    return mean + sigma * z


def _lane(row, engine, key, sigma, mean, max_steps, x0, alpha, per):
    """One lane: walkers row[0], …, row[0] + row[1] − 1 in turn; (steps completed, final status) of each.

    A walker ends at its first failed step (its status) or after ``max_steps`` completed steps
    (censored: status WALKING); the lane then starts the next walker from ``x0``.
    """
    first, count = row[0].astype(jnp.uint32), row[1].astype(jnp.int32)
    slope = lambda j, k: _walker_slope(key, mean, sigma, first + j.astype(jnp.uint32), k)

    def body(c):
        j, x, g, k, steps, codes = c
        g1 = slope(j, k + 1)
        x1, status = terrain_step(engine, x, g, g1, alpha)
        ok = status == Status.WALKING
        k1 = k + ok.astype(jnp.int32)
        done = ~ok | (k1 >= max_steps)
        steps = jnp.where(done, steps.at[j].set(k1), steps)
        codes = jnp.where(done, codes.at[j].set(status), codes)
        j1 = j + done.astype(jnp.int32)
        x = jnp.where(done, x0, jnp.where(ok, x1, x))
        return j1, x, jnp.where(done, slope(j1, 0), g1), jnp.where(done, 0, k1), steps, codes

    zero = constant_like(row, 0, (), jnp.int32)  # batched with the lane: one batching pass (numerics.carries)
    init = (zero, x0, slope(zero, 0), zero, constant_like(row, -1, (per,), jnp.int32),
            constant_like(row, Status.WALKING, (per,), jnp.int32))
    *_, steps, codes = jax.lax.while_loop(lambda c: c[0] < count, body, init)
    return steps, codes


def monte_carlo_mfpt(engine, sigma: float, mean: float, x0, alpha: float, *, walkers: int = 100_000,
                     max_steps: int = 10_000, seed: int = 0, lanes: int | None = None, **batch_kw) -> MonteCarloEstimate:
    """MFPT by direct simulation of ``walkers`` independent walkers (module docstring, (b)).

    Arguments:
        engine: a :class:`ClosedFormTerrain` or :class:`IntegratedTerrain` (either model).
        sigma: σ of the slopes [rad].
        mean: γ̄ [rad].
        x0: the start state on the section (reduced (0, θ̇) or full (0, φ, θ̇, φ̇)).
        alpha: α [rad] (the terrain rule).
        walkers: number of walkers (≥ 2).
        max_steps: steps after which a walker is censored (≥ 1).
        seed: the slopes' seed.
        lanes: walkers run side by side; None: ⌈walkers / WALKERS_PER_LANE⌉, at most :data:`LANES`
            (more lanes suit a GPU); the result does not depend on it.
        batch_kw: passed to ``batch_apply`` (mesh, progress).

    Returns:
        The :class:`MonteCarloEstimate`.

    Raises:
        RimlessError: ``lanes`` < 1.
    """
    t0 = time.perf_counter()
    walkers = int(walkers)
    if lanes is not None and int(lanes) < 1:
        raise RimlessError(f"lanes must be >= 1 (walkers side by side), got {lanes}")
    lanes = min(LANES, math.ceil(walkers / WALKERS_PER_LANE)) if lanes is None else int(lanes)
    lanes = max(1, min(lanes, walkers))
    per = math.ceil(walkers / lanes)
    first = np.arange(lanes) * per
    rows = as_rows(first, np.clip(walkers - first, 0, per))
    args = (engine, jax.random.PRNGKey(int(seed)), jnp.asarray(sigma, jnp.float64), jnp.asarray(mean, jnp.float64),
            jnp.asarray(int(max_steps), jnp.int32), jnp.asarray(x0, jnp.float64), jnp.asarray(alpha, jnp.float64), per)
    steps, codes = batch_apply(_lane, rows, args, chunk_size=lanes, desc="walkers", **batch_kw)
    steps, codes = steps.ravel()[:walkers], codes.ravel()[:walkers]
    steps = steps.astype(np.float64)
    names, counts = np.unique(codes, return_counts=True)
    return MonteCarloEstimate(
        mfpt_steps=float(steps.mean()), stderr=float(steps.std(ddof=1) / math.sqrt(walkers)), walkers=walkers,
        max_steps=int(max_steps), censored=int(np.sum(codes == Status.WALKING)),
        failures=[(status_name(c), int(n)) for c, n in zip(names, counts)], seed=int(seed),
        seconds=time.perf_counter() - t0, first_passage=steps.astype(np.int64),
    )


def check_request(sigma, controller: str, method: str, model: str, alpha: float, *, walkers: int = 2,
                  max_steps: int | None = None, n_theta_dot: int = 3, dz: float = 1.0, max_levels: int = 1) -> None:
    """Check a :func:`metastability` request before any work.

    Raises:
        RimlessError: naming the field: σ not a finite number in (0, α), an unknown controller,
            method or model, the Markov chain asked of the full model, fewer than 2 walkers,
            ``max_steps`` < 1, fewer than 3 θ̇ nodes, a slope bin width that does not divide
            [−Z_MAX, Z_MAX] (2 Z_MAX / dz an integer) or fewer than 1 mesh level.
    """
    try:
        s = float(sigma)
    except (TypeError, ValueError):
        raise RimlessError(f"sigma must be a number [rad], got {sigma!r}") from None
    if not (math.isfinite(s) and 0 < s < alpha):
        raise RimlessError(f"sigma must be finite, > 0 and < alpha = {alpha:.4f} rad ({math.degrees(alpha):.2f} deg), "
                           f"got {sigma!r} rad ({math.degrees(s):.4g} deg)")
    for name, value, allowed in (("controller", controller, CONTROLLERS), ("method", method, METHODS),
                                 ("model", model, MODELS)):
        if value not in allowed:
            raise RimlessError(f"unknown {name} {value!r}: use one of {', '.join(allowed)}")
    if model == "full" and method != "montecarlo":
        raise RimlessError("the full model's section state is 3-D: its MFPT is by Monte Carlo only (method montecarlo)")
    if int(walkers) < 2:
        raise RimlessError(f"walkers must be >= 2 (a standard error needs two), got {walkers}")
    if max_steps is not None and int(max_steps) < 1:
        raise RimlessError(f"max_steps must be >= 1, got {max_steps}")
    if int(n_theta_dot) < 3 or int(max_levels) < 1:
        raise RimlessError(f"the mesh needs >= 3 theta_dot nodes and >= 1 level, got {n_theta_dot}, {max_levels}")
    bins = 2 * Z_MAX / dz if isinstance(dz, (int, float)) and dz > 0 else math.nan
    if not (math.isfinite(bins) and abs(bins - round(bins)) < 1e-9 and 1 <= round(bins) <= 1000):
        raise RimlessError(f"the slope bin width dz must divide [-{Z_MAX:g}, {Z_MAX:g}] (2 * {Z_MAX:g} / dz an integer "
                           f"in 1..1000), got {dz!r}")


def build_engine(params: WheelParams, controller: str, phi0: float, *, model: str = "reduced",
                 integrated: bool = False, kp: float = 100.0, kd: float = 20.0):
    """The terrain step of a controller, built as the ``roa``/``simulate`` commands build it.

    Open loop (φ ≡ φ0) and DT: closed form on the reduced model unless ``integrated``; CT, and the
    full model (PFL tracking the reference, eq. 11): integrated.

    Arguments:
        params: the wheel on the mean slope γ̄ (the designs' slope).
        controller: ``none``, ``dt`` or ``ct``.
        phi0: the nominal torso angle [rad].
        model: ``reduced`` or ``full``.
        integrated: integrate the reduced model for ``none``/``dt`` too.
        kp: PFL gain [1/s²] (full model).
        kd: PFL gain [1/s] (full model).

    Returns:
        (engine, the start state on the section): reduced (0, θ̇*), full (0, φ0, θ̇*, 0).

    Raises:
        RimlessError: a failed design (``design_dt``/``design_ct``), or (full model) PFL gains whose
            torso error is too fast for the θ engine (``control.pfl.check_theta_engine_rate``).
    """
    from rimless_jax.control import design_ct, design_dt

    dt = design_dt(params, phi0, n_check=0) if controller == "dt" else None
    ct = design_ct(params, phi0) if controller == "ct" else None
    ref = make_reference(controller, phi0, dt=dt, ct=ct)
    thd = nominal_theta_dot0(params, phi0)
    if model == "full":
        from rimless_jax.control.pfl import check_theta_engine_rate

        system = full_closed_loop(ref, params, kp=kp, kd=kd)
        check_theta_engine_rate(kp, kd, FULL_CONFIG.steps_for(system), "metastability (full model, theta engine)")
        return IntegratedTerrain(system, FULL_CONFIG), jnp.array([0.0, phi0, thd, 0.0])
    if controller == "ct" or integrated:
        return IntegratedTerrain(ReducedSystem(params, ref)), jnp.array([0.0, thd])
    return ClosedFormTerrain(params, ref), jnp.array([0.0, thd])


@dataclass(frozen=True)
class MetastabilityResult:
    """What ``rimless-jax metastability --json`` prints (``report()``); a method that did not run is None."""

    sigma: float
    """σ of the slopes [rad]."""
    mean_slope: float
    """γ̄ [rad]."""
    controller: str
    """``none``, ``dt`` or ``ct``."""
    model: str
    """``reduced`` or ``full``."""
    engine: str
    """``closed_form`` or ``integrated``."""
    phi0: float
    """Nominal torso angle [rad]."""
    theta_dot_star: float
    """θ̇*(0) of the start [rad/s]."""
    markov: MarkovEstimate | None
    """The chain (method markov or both)."""
    montecarlo: MonteCarloEstimate | None
    """The walkers (method montecarlo or both)."""
    seconds: float = 0.0
    """Wall time, designs included [s]."""

    @property
    def z_score(self) -> float | None:
        """(MC − Markov)/MC standard error; None unless both ran and no walker was censored."""
        m, c = self.markov, self.montecarlo
        if m is None or c is None or c.censored or not c.stderr > 0:
            return None
        return (c.mfpt_steps - m.mfpt_steps) / c.stderr

    @property
    def agree(self) -> bool | None:
        """|MC − Markov| ≤ 3 standard errors + the chain's last mesh change (its discretisation error
        estimate); None where ``z_score`` is."""
        z = self.z_score
        if z is None:
            return None
        m, c = self.markov, self.montecarlo
        mesh = m.mesh_change * m.mfpt_steps if math.isfinite(m.mesh_change) else 0.0
        return bool(abs(c.mfpt_steps - m.mfpt_steps) <= 3 * c.stderr + mesh)

    def report(self) -> dict:
        """The JSON object: ``mfpt_steps`` per method, ``lambda2``, ``mesh_size``, ``walkers``, ``stderr``, ..."""
        m, c = self.markov, self.montecarlo
        mfpt = {}
        out = {"sigma": self.sigma, "controller": self.controller, "model": self.model, "engine": self.engine,
               "mean_slope": self.mean_slope, "phi0": self.phi0, "theta_dot_star": self.theta_dot_star}
        if m is not None:
            mfpt["markov"] = m.mfpt_steps
            mfpt["markov_eigen"] = m.mfpt_eigen_steps
            out |= {"lambda2": m.lambda2, "mesh_size": m.mesh_size, "n_theta_dot": m.n_theta_dot,
                    "n_slopes": m.n_slopes, "mesh_converged": m.converged, "mesh_change": m.mesh_change,
                    "mesh_changes": m.mesh_changes,
                    "exit_probability": m.exit_probability, "theta_dot_range": list(m.theta_dot_range),
                    "refinement": [lv.report() for lv in m.levels],
                    "qsd_theta_dot": m.qsd_theta_dot, "qsd_density": m.qsd_density}
        if c is not None:
            mfpt["montecarlo"] = c.mfpt_steps
            out |= {"walkers": c.walkers, "stderr": c.stderr, "max_steps": c.max_steps, "censored": c.censored,
                    "failures": [list(f) for f in c.failures], "seed": c.seed}
        out["mfpt_steps"] = mfpt
        if m is not None and c is not None:
            out |= {"z_score": self.z_score, "agree": self.agree}
        out["seconds"] = self.seconds
        return out


def metastability(
    sigma: float,
    *,
    params: WheelParams = WheelParams(),
    controller: str = "none",
    phi0: float | None = None,
    method: str = "both",
    model: str = "reduced",
    integrated: bool = False,
    n_theta_dot: int = 100,
    dz: float = 1.0,
    max_levels: int | None = None,
    rtol: float = 0.02,
    walkers: int = 100_000,
    max_steps: int | None = None,
    seed: int = 0,
    lanes: int | None = None,
    kp: float = 100.0,
    kd: float = 20.0,
    progress: bool | None = None,
    engine=None,
) -> MetastabilityResult:
    """MFPT on i.i.d. N(γ̄, σ²) slopes by the Markov chain and/or Monte Carlo (module docstring).

    Arguments:
        sigma: σ of the per-step slope [rad].
        params: the wheel; ``params.slope`` is the mean slope γ̄.
        controller: ``none`` (φ ≡ φ0), ``dt`` or ``ct``.
        phi0: nominal torso angle [rad]; default the paper's :data:`~rimless_jax.model.paper.PHI0`.
        method: ``markov``, ``montecarlo`` or ``both``.
        model: ``reduced`` or ``full`` (PFL, eq. 11; Monte Carlo only).
        integrated: integrate the reduced model for ``none``/``dt`` too (a cross-check; slower).
        n_theta_dot: θ̇ nodes of the coarsest mesh.
        dz: slope bin width of the coarsest mesh, in σ (halved per level; :func:`slope_rule`).
        max_levels: most mesh levels; None: 5 for the closed-form step, 4 for an integrated one
            (level 4 of the CT chain at σ = 2.5° has 23206 states, each an integrated step per slope node:
            the chain meets the 2 % rule there, 1.05 %, in about two minutes on 2 cores; at 3 levels
            it had not, 2.7 %).
        rtol: mesh refinement tolerance on the MFPT (0.02: 2 %).
        walkers: Monte Carlo walkers.
        max_steps: censoring step count; None: 20 × the chain's MFPT (at least 1000) when the chain
            ran, else 10 000.
        seed: the walkers' slopes' seed.
        lanes: walkers side by side (None: :func:`monte_carlo_mfpt`'s default).
        kp: PFL gain [1/s²] (full model).
        kd: PFL gain [1/s] (full model).
        progress: progress bars (None: when there are many chunks).
        engine: (engine, start state) from :func:`build_engine` to reuse across calls (a σ sweep);
            None builds it (a controller design).

    Returns:
        The :class:`MetastabilityResult`.

    Raises:
        RimlessError: bad input (:func:`check_request`, ``resolve_phi0``), a failed design, or a
            chain that never absorbs.
    """
    t0 = time.perf_counter()
    alpha = float(params.alpha)
    check_request(sigma, controller, method, model, alpha, walkers=walkers, max_steps=max_steps,
                  n_theta_dot=n_theta_dot, dz=dz, max_levels=1 if max_levels is None else max_levels)
    phi0 = resolve_phi0(params, paper.PHI0 if phi0 is None else phi0)
    eng, x0 = engine if engine is not None else build_engine(params, controller, phi0, model=model,
                                                              integrated=integrated, kp=kp, kd=kd)
    sigma, mean = float(sigma), float(params.slope)
    start = float(x0[eng.theta_dot_index])
    batch_kw = {"progress": progress}
    mk = mc = None
    if max_levels is None:
        max_levels = 5 if isinstance(eng, ClosedFormTerrain) else 4
    if method in ("markov", "both"):
        mk = markov_mfpt(eng, sigma, mean, start, alpha, n_theta_dot=n_theta_dot, dz=dz,
                         max_levels=max_levels, rtol=rtol, **batch_kw)
    if method in ("montecarlo", "both"):
        if max_steps is None:
            max_steps = max(1000, math.ceil(20 * mk.mfpt_steps)) if mk is not None else 10_000
        mc = monte_carlo_mfpt(eng, sigma, mean, x0, alpha, walkers=walkers, max_steps=max_steps, seed=seed, lanes=lanes,
                              **batch_kw)
    return MetastabilityResult(
        sigma=sigma, mean_slope=mean, controller=controller, model=model,
        engine="closed_form" if isinstance(eng, ClosedFormTerrain) else "integrated", phi0=float(phi0),
        theta_dot_star=start, markov=mk, montecarlo=mc, seconds=time.perf_counter() - t0,
    )
