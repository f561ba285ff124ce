"""Controllers tuned by gradient (issue 13, part 3): a wider region of attraction (objective (a))
and a longer mean first passage time on rough terrain (objective (b)), for DT and CT.

The paper's designs are LQR designs (eq. 7's DLQR gain K, §3.2's transverse LQR k(θ)); they
optimise a local quadratic cost, not the region of attraction. Here the controller's
parameters x are tuned by gradient ascent (``optax.adam``) on a smooth surrogate of the ROA and
the result is checked by the exact measure of the ROA study:

* **Exact measure** (objective (a)): the upper end y_hi of the recovered interval of
  y = θ̇ − θ̇* at the section θ = 0 (``analysis.empirical.empirical_roa``: grid plus batched
  bisection; recovered = every step walks and |θ̇_N − θ̇*| ≤ conv_tol after N steps). The
  lower end is not the objective: on the paper's gait both loops recover every start down to
  the grid's edge (an open end; a faster start only walks faster), so the width is y_hi −
  y_min of the grid and only y_hi can move. The upper end is the roll-back edge: a start
  with θ̇ too far above θ̇* (θ̇ > 0, rolling backwards) rolls back over the spoke at +α
  (BACKWARD).
* **Surrogate**: the soft recovered fraction of a fixed window of starts y_1 … y_M at θ = 0,

      S(x) = (1/M) Σ_i  Π_k σ(m_ik(x)/τ) · σ((tol² − e_i(x)²)/(τ_c tol²)),

  m_ik the margins of the inequalities that decide whether step k of run i walks (each
  normalised by π*² = (m̃(0) θ̇*)², see below), e_i = θ̇_N − θ̇* the run's convergence error and
  σ the logistic function: S → the recovered fraction as τ, τ_c → 0, and S · (window width) is
  a soft recovered length, whose upper part moves with y_hi.

DT (x = K [s], φ_ref = φ0 + K (θ̇ − θ̇*) held for the step): every closed-loop step is a
constant-φ step, so the margins are those of the closed form (``poincare.exact_step_margins``:
roll-back, reach heel-strike, complete the post-impact swing) — the surrogate is exact up to
σ and a smooth φ clip (softplus corners of width ``phi_width``: the hard clip's gradient is
0 in saturation and undefined at the corner), and its gradient is forward mode (``jax.jacfwd``,
one parameter) through the N-step closed-form iteration.

CT (x = Δc [s], k(θ) = k_LQR(θ) + Σ_{j<m} Δc_j T_j(θ/α): the first m Chebyshev coefficients of
the gain, via ``eqx.tree_at`` on ``CTDesign.k_cheb``): φ varies within a step, so the steps
are integrated. The θ engine (``simulate.theta``) integrates only forward-rolling phases, and
the upper-end starts roll back (θ̇ > 0), so the first roll-back is integrated here in θ with
E = θ̇² (Hénon's trick, as the θ engine does forwards): dE/dθ = 2 θ̈, up towards +α with
θ̇ = +√E. The roll-back margin is −min_θ E (E continued past the turning point with θ̇ = 0:
negative iff the wheel turned before +α); the wheel then comes forward from the turning point
θ_t (E = 0) to θ = 0, and the run continues with ``simulate.rollout`` on the θ engine for N
steps (the exact engine's N steps: its first step is the roll-back, the swing forward through
θ = 0 and the step after it). The rollout's walking status is a factor without a derivative
(the θ engine's stall test carries none); the gradient is forward mode (``jax.jacfwd``: m
parameters, and a forward pass through the θ engine compiles in half the time of a reverse one).

Objectives are pluggable: a :class:`TuningProblem` holds the surrogate (an ``eqx.Module``
x ↦ scalar, to maximise), the start x0 and the exact measure (a host function x ↦
:class:`Measure`); :func:`tune` runs any of them.

**Objective (b), DT** (:func:`dt_mfpt_problem`): the mean first passage time (MFPT: steps
completed before the first failing step) on terrain with i.i.d. slopes γ_k ~ N(γ̄, σ²)
(``analysis.metastability``). Surrogate: M walkers from the nominal state θ̇*(0), each on its
own fixed slope sequence γ_ik = γ̄ + σ z_ik (z drawn once from the seed: common random numbers,
so S is a deterministic smooth function of K), stepping by the closed-form terrain step
(``poincare.exact_terrain_margins``) with the smooth φ clip,

    S(K) = (1/M) Σ_i Σ_{k=1}^{N} Π_{j≤k} σ(reach_ij/(π*² τ)) σ(complete_ij/(π*² τ)) · 1[terrain_ok],

which tends to the sample mean of min(T_i, N) as τ → 0 and the clip's corner width → 0, and to the MFPT as M, N → ∞ (N is a
few MFPTs: the censored part is e^{−N/MFPT}). Exact measure: the MFPT of the Markov chain on
(θ̇, slope) (``analysis.metastability.markov_mfpt``, mesh refined until the MFPT changes by
< 2 %: its last change is the resolution). The closed-form surrogate is exact up to σ and the
smooth clip, so its gradient (forward mode) is that of the sampled MFPT.

**Objective (b), CT** (:func:`ct_mfpt_problem`; x = Δc as for (a)): the same soft mean of min(T, N)
(:class:`CTSoftFirstPassage`), each terrain step integrated: the pre-impact half from θ = 0 to −α
on the plant of slope γ_k and, after the impact (eq. 4a) and the rotation θ⁺ = α + γ_{k+1} − γ_k,
the post-impact half to θ = 0 on the plant of slope γ_{k+1}, both in θ with E = θ̇²
(:func:`energy_pass`: fixed Dopri5 steps, E continued past a turning point with θ̇ = 0, so a
stalling half has min E < 0); the margins are min E over each half's nodes (units θ̇*(0)²). A
hard surrogate (τ → 0) counts the steps of the integrated CT walkers on its slopes (tested).
Exact measure: Monte Carlo walkers on fresh slopes (``analysis.metastability.monte_carlo_mfpt``,
the ``metastability`` command's CT engine), better iff the MFPT grew by more than 2√2 standard
errors; the CT Markov chain (every transition integrated) does not meet its 2 % mesh rule in
minutes, so it is not the measure here.

Derivation: docs/derivations.md#controllers-tuned-by-gradient
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from rimless_jax.analysis.empirical import VALUES_BATCH_CONFIG, ClosedFormEngine, IntegratedEngine, empirical_roa
from rimless_jax.control.ct import CTDesign, CTTorso, design_ct
from rimless_jax.control.dt import DTDesign, DTTorso, design_dt
from rimless_jax.control.terrain import terrain_ok
from rimless_jax.control.torso_range import PHI_EPS, phi_bounds
from rimless_jax.errors import RimlessError
from rimless_jax.model.dynamics import reduced_dynamics, reduced_mass
from rimless_jax.model.impact import reduced_impact_map
from rimless_jax.model.dynamics import reduced_first_integral_potential as W
from rimless_jax.model.params import WheelParams
from rimless_jax.model.types import Scalar
from rimless_jax.numerics import safe_sqrt
from rimless_jax.poincare.exact import exact_step_margins, exact_terrain_margins, max_potential
from rimless_jax.simulate.rollout import rollout
from rimless_jax.simulate.swing import SolverConfig
from rimless_jax.simulate.systems import ReducedSystem
from rimless_jax.status import Status

__all__ = [
    "CTSoftFirstPassage", "CTSoftRecovery", "DTSoftFirstPassage", "DTSoftRecovery", "Measure", "TuningProblem", "TuningResult", "ct_problem",
    "ct_mfpt_problem", "dt_mfpt_problem", "dt_problem", "energy_pass", "dt_roll_back_bound", "exact_upper_end", "gradient_check", "smooth_clip_phi",
    "surrogate_gradient", "tune", "tune_ct", "tune_ct_mfpt", "tune_dt", "tune_dt_mfpt",
]

CT_TUNED_COEFFICIENTS = 3
"""m: the CT gain's Chebyshev coefficients tuned by default (T0, T1, T2 of k(θ))."""
DT_ITERATIONS, DT_LEARNING_RATE = 40, 0.03
"""Adam iterations and step size [s] of :func:`tune_dt` by default."""
CT_ITERATIONS, CT_LEARNING_RATE = 15, 0.05
"""Adam iterations and step size [s] of :func:`tune_ct` by default (each CT iteration integrates)."""
MFPT_SIGMA = math.radians(1.0)
"""σ of the slopes of :func:`dt_mfpt_problem` by default [rad] (the metastability study's middle)."""
MFPT_MAX_MULTIPLIER = 0.95
"""|A + B K| bound that keeps the nominal cycle stable while tuning for the MFPT (:func:`dt_mfpt_problem`)."""
MFPT_ITERATIONS, MFPT_LEARNING_RATE = 30, 0.05
"""Adam iterations and step size [s] of :func:`tune_dt_mfpt` by default."""
CT_MFPT_SIGMA = math.radians(3.0)
"""σ of the slopes of :func:`ct_mfpt_problem` by default [rad]: the CT loop walks ~35 steps there."""
CT_MFPT_ITERATIONS = 15
"""Adam iterations of :func:`tune_ct_mfpt` by default (step size ``CT_LEARNING_RATE``)."""


def smooth_clip_phi(phi: Scalar, params: WheelParams, width: Scalar) -> Scalar:
    """A smooth ``control.torso_range.clip_phi``: softplus corners of width ``width``.

    lo + w softplus((φ − lo)/w) − w softplus((φ − hi)/w), [lo, hi] = [γ + ε, π/2 + γ − ε]:
    strictly inside (lo, hi), within w log 2 of the hard clip, and equal to φ up to
    w e^{−d/w} at a distance d from both bounds.

    Arguments:
        phi: the torso reference φ [rad] (traceable).
        params: the wheel (its slope γ sets the range).
        width: the corner width w [rad] (> 0).

    Returns:
        The smoothly clipped φ [rad].
    """
    lo, hi = phi_bounds(params)
    sp = lambda z: width * jax.nn.softplus(z / width)
    return lo + sp(phi - lo) - sp(phi - hi)


def _log_survival(margin, scale, tau):
    return jax.nn.log_sigmoid(margin / (scale * tau))


def _log_converged(err, tol, tau_c):
    return jax.nn.log_sigmoid((tol * tol - err * err) / (tau_c * tol * tol))


def _energy_field(pol, plant: WheelParams, sign):
    """dE/dθ = 2 θ̈(θ, θ̇ = sign·√E) of the reduced plant under the law ``pol`` (θ̇ = 0 where E ≤ 0:
    the continuation past a turning point, whose E keeps falling, so a stall has a negative margin)."""

    def f(th, e, args=None):
        x = jnp.stack([th, sign * safe_sqrt(e)])
        return 2.0 * reduced_dynamics(x, pol(x, None), plant)[1]

    return f


def energy_pass(pol, plant: WheelParams, theta0, theta1, e0, sign, n: int):
    """E = θ̇² of the reduced model along θ from ``theta0`` to ``theta1`` (Hénon's trick, eq. (2) divided by θ̇).

    dE/dθ = 2 θ̈(θ, θ̇, φ = pol(θ, θ̇)) with θ̇ = sign·√E, by ``n`` fixed Dopri5 steps (diffrax,
    forward-mode adjoint: the surrogates' gradients are ``jax.jacfwd``).

    Arguments:
        pol: a reduced-model torso-angle policy (state feedback: called with ctx None).
        plant: the wheel the flow runs on (its slope: the current terrain segment).
        theta0: start angle [rad].
        theta1: end angle [rad].
        e0: E at theta0 [(rad/s)²].
        sign: −1 rolling forward (θ decreasing), +1 rolling back.
        n: Runge–Kutta steps.

    Returns:
        (the n + 1 nodes θ_j [rad], E at them [(rad/s)²]).

    Why not callback-free: diffrax checks traced end points and ``SaveAt(ts=...)`` with
    ``eqx.error_if`` host callbacks, which keep the surrogates' compiled gradients out of the
    persistent compilation cache; a variant without them (s ∈ [0, 1] as the variable, the steps
    as the nodes, no throw) gives the same numbers but compiled the CT surrogate's gradient in
    24.6 s instead of 17.3 s (``benchmarks/bench_energy_pass.py``, 2026-12-20), so every cold run
    and the test suite would pay more than a repeated ``tune`` saves.
    """
    # Round-off in θ0 + (θ1 − θ0) s can put a node an ulp outside [θ0, θ1], which diffrax's runtime
    # check of SaveAt(ts) refuses, and XLA may recompute a traced end point (a turning point θ_t)
    # separately in each fusion that reads it, two copies an ulp apart (e.g. by a fused multiply-add):
    # the check fired so in 2026-12-21's fifth session, and again in the eighth once the θ engine's
    # kink location changed the program around it (an optimisation barrier on the ends and exact
    # clipping had held in between; tests/test_tuning.py::test_ct_surrogate_gradient_matches_central_differences).
    # So the ends are saved by diffrax's own t0/t1 flags (no check) and the interior nodes are kept a
    # margin inside them, far beyond any ulp of a recomputed end: 1e-12 of the span, at least 8 ulps
    # of the ends, at most a quarter of the span (a node moves by at most that: E by ~1e-12 of its range).
    theta0, theta1 = jax.lax.optimization_barrier((jnp.asarray(theta0), jnp.asarray(theta1)))
    lo, hi = jnp.minimum(theta0, theta1), jnp.maximum(theta0, theta1)
    eps = jnp.finfo(jnp.result_type(lo)).eps
    margin = jnp.minimum(0.25 * (hi - lo), jnp.maximum(1e-12 * (hi - lo), 8 * eps * jnp.maximum(jnp.abs(lo), jnp.abs(hi))))
    inner = jnp.clip(theta0 + (theta1 - theta0) * jnp.linspace(0.0, 1.0, n + 1)[1:-1], lo + margin, hi - margin)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(_energy_field(pol, plant, sign)), diffrax.Dopri5(), theta0, theta1, (theta1 - theta0) / n, e0,
        stepsize_controller=diffrax.ConstantStepSize(), saveat=diffrax.SaveAt(t0=True, ts=inner, t1=True),
        adjoint=diffrax.ForwardMode(), max_steps=n + 1,
    )
    ts = jnp.concatenate([jnp.reshape(theta0, (1,)), inner, jnp.reshape(theta1, (1,))])
    return ts, sol.ys


class DTSoftRecovery(eqx.Module):
    """The DT surrogate S(K): soft recovered fraction of the starts (module docstring).

    Called with x = [K] [s]; closed-form steps (``poincare.exact_step_margins``).
    """

    params: WheelParams
    phi0: jax.Array
    """φ0 [rad]."""
    theta_dot_star: jax.Array
    """θ̇* at θ = 0 [rad/s] (the target of convergence)."""
    starts: jax.Array
    """The offsets y_i = θ̇ − θ̇* of the starts at θ = 0 [rad/s]."""
    conv_tol: jax.Array
    """The exact measure's convergence tolerance [rad/s]."""
    scale: jax.Array
    """π*² = (m̃(0) θ̇*)²: the margins' unit."""
    tau: jax.Array
    """Temperature τ of σ(margin/(π*² τ)) (dimensionless)."""
    tau_conv: jax.Array
    """Temperature τ_c of the convergence factor (dimensionless)."""
    phi_width: jax.Array
    """Corner width of the smooth φ clip [rad]."""
    n_steps: int = eqx.field(static=True)
    """Steps per run N (the exact measure's)."""

    def _phi(self, K, v):
        return smooth_clip_phi(self.phi0 + K * (v - self.theta_dot_star), self.params, self.phi_width)

    def _step_log(self, m):
        s, t = self.scale, self.tau
        return _log_survival(m.back, s, t) + _log_survival(m.reach, s, t) + _log_survival(m.complete, s, t)

    def survival(self, x) -> jax.Array:
        """Soft survival of every start: Π_k σ(m_k/τ) · σ(convergence) (shape (M,)).

        Arguments:
            x: [K] [s].

        Returns:
            (M,) values in (0, 1).
        """
        K = jnp.asarray(x)[0]
        p, zero = self.params, jnp.zeros(())

        def one(y):
            v0 = self.theta_dot_star + y
            m = exact_step_margins(zero, v0, self._phi(K, v0), p)

            def body(c, _):
                v, ls = c
                mk = exact_step_margins(zero, v, self._phi(K, v), p)
                return (mk.theta_dot_next, ls + self._step_log(mk)), None

            (v, ls), _ = jax.lax.scan(body, (m.theta_dot_next, self._step_log(m)), None, length=self.n_steps - 1)
            return jnp.exp(ls + _log_converged(v - self.theta_dot_star, self.conv_tol, self.tau_conv))

        return jax.vmap(one)(self.starts)

    def __call__(self, x) -> jax.Array:
        """S(x): the mean soft survival over the starts (dimensionless, in (0, 1)).

        Arguments:
            x: [K] [s].

        Returns:
            The surrogate (a scalar).
        """
        return jnp.mean(self.survival(x))


def _with_cheb(design: CTDesign, x) -> CTDesign:
    """The CT design with k_cheb[:m] += x (m = len(x)): the tuned CT law of both CT objectives."""
    x = jnp.asarray(x)
    return eqx.tree_at(lambda d: d.k_cheb, design, design.k_cheb.at[: x.shape[0]].add(x))


class CTSoftRecovery(eqx.Module):
    """The CT surrogate S(Δc): soft recovered fraction of the starts (module docstring).

    Called with x = Δc [s], the additions to the first m Chebyshev coefficients of k(θ).
    """

    design: CTDesign
    """The CT design whose gain is tuned (the LQR design)."""
    starts: jax.Array
    """The offsets y_i = θ̇ − θ̇*(0) of the starts at θ = 0 [rad/s]."""
    conv_tol: jax.Array
    """The exact measure's convergence tolerance [rad/s]."""
    scale: jax.Array
    """θ̇*(0)²: the roll-back margin's unit ((rad/s)²)."""
    tau: jax.Array
    """Temperature τ of the roll-back margin (dimensionless)."""
    tau_conv: jax.Array
    """Temperature τ_c of the convergence factor (dimensionless)."""
    n_steps: int = eqx.field(static=True)
    """Steps per run N (the exact measure's)."""
    n_back: int = eqx.field(static=True, default=24)
    """Fixed Runge–Kutta steps of the roll-back and of the swing back to θ = 0."""
    config: SolverConfig = eqx.field(static=True, default=SolverConfig(engine="theta", theta_steps=8))
    """The rollout's engine: the θ engine (forward-rolling phases only; no time-engine fallback)."""

    def law(self, x) -> CTDesign:
        """The CT design with k_cheb[:m] += x (everything else the base design's).

        Arguments:
            x: (m,) additions to the Chebyshev coefficients of k(θ) [s].

        Returns:
            The tuned :class:`~rimless_jax.control.ct.CTDesign`.
        """
        return _with_cheb(self.design, x)

    def _pass(self, pol, theta0, theta1, e0, sign):
        """E = θ̇² along θ from theta0 to theta1 on the design's plant (:func:`energy_pass`)."""
        return energy_pass(pol, self.params, theta0, theta1, e0, sign, self.n_back)

    @property
    def params(self) -> WheelParams:
        """The wheel."""
        return self.design.params

    def _roll_back(self, pol, v0):
        """(roll-back margin, θ̇ back at θ = 0) of a start (0, v0) with v0 > 0 (module docstring)."""
        a = self.params.alpha
        ts, es = self._pass(pol, jnp.zeros(()), jnp.asarray(a), v0 * v0, 1.0)
        margin = -jnp.min(es)
        # The turning point θ_t (E = 0) in the cell before the first node with E ≤ 0: Newton on
        # the cubic Hermite interpolant of E (node values and slopes dE/dθ), from the chord's root.
        j = jnp.argmax(es <= 0)
        turned = jnp.any(es <= 0)
        j = jnp.where(turned, jnp.maximum(j, 1), es.shape[0] - 1)
        f = _energy_field(pol, self.params, 1.0)
        e_a, e_b, h = es[j - 1], es[j], ts[j] - ts[j - 1]
        d_a, d_b = h * f(ts[j - 1], e_a), h * f(ts[j], e_b)
        s = jnp.where(turned, e_a / jnp.where(e_a - e_b > 0, e_a - e_b, 1.0), 1.0)
        for _ in range(4):
            herm = (2 * s**3 - 3 * s**2 + 1) * e_a + (s**3 - 2 * s**2 + s) * d_a + (3 * s**2 - 2 * s**3) * e_b \
                + (s**3 - s**2) * d_b
            slope = (6 * s**2 - 6 * s) * (e_a - e_b) + (3 * s**2 - 4 * s + 1) * d_a + (3 * s**2 - 2 * s) * d_b
            s = jnp.clip(s - herm / jnp.where(slope < 0, slope, -1.0), 0.0, 1.0)
        theta_t = ts[j - 1] + jnp.where(turned, s, 1.0) * h
        _, ef = self._pass(pol, theta_t, jnp.zeros(()), jnp.zeros(()), -1.0)
        return margin, -safe_sqrt(ef[-1])

    def survival(self, x) -> jax.Array:
        """Soft survival of every start (shape (M,)): σ(roll-back) · walked · σ(convergence).

        Arguments:
            x: (m,) Chebyshev coefficient additions [s].

        Returns:
            (M,) values in [0, 1).
        """
        d = self.law(x)
        pol = CTTorso(d)
        system = ReducedSystem(d.params, pol)
        target = d.theta_dot0

        def one(y):
            v0 = target + y
            m_back, v_back = self._roll_back(pol, jnp.abs(v0))
            rolls_back = v0 > 0
            log_s = jnp.where(rolls_back, _log_survival(m_back, self.scale, self.tau), 0.0)
            v_start = jnp.where(rolls_back, v_back, v0)
            r = rollout(system, jnp.stack([jnp.zeros(()), v_start]), self.n_steps, self.config)
            err = r.steps.x_end[-1, 1] - target
            s = jnp.exp(log_s + _log_converged(err, self.conv_tol, self.tau_conv))
            return jnp.where(r.status == Status.WALKING, s, 0.0)

        return jax.vmap(one)(self.starts)

    def __call__(self, x) -> jax.Array:
        """S(x): the mean soft survival over the starts (dimensionless, in [0, 1)).

        Arguments:
            x: (m,) Chebyshev coefficient additions [s].

        Returns:
            The surrogate (a scalar).
        """
        return jnp.mean(self.survival(x))



def _soft_first_passages(step, slopes, start, alpha, scale, tau) -> jax.Array:
    """Σ_k Π_{j≤k} σ(reach_j/(scale τ)) σ(complete_j/(scale τ)) of every walker (objective (b)'s surrogates).

    Arguments:
        step: (θ̇, γ_k, γ_{k+1}) ↦ (θ̇ at the next section, reach, complete): one terrain step with
            the margins of its two halves (units of ``scale``).
        slopes: (M, N + 1) slopes of the walkers' segments [rad].
        start: every walker's θ̇ at θ = 0 [rad/s].
        alpha: α [rad] (the terrain rule ``terrain_ok``).
        scale: the margins' unit.
        tau: the temperature τ.

    Returns:
        (M,) soft min(T_i, N).
    """

    def one(gammas):
        def body(c, g):
            v, log_alive, total = c
            v1, reach, complete = step(v, g[0], g[1])
            # a segment outside the model ends the walk, as OFF_TERRAIN does (no gradient: exp(−750) is 0)
            log_step = jnp.where(terrain_ok(g[0], g[1], alpha),
                                 _log_survival(reach, scale, tau) + _log_survival(complete, scale, tau), -750.0)
            log_alive = log_alive + log_step
            # a dead walker walks on from a harmless stand-in (its weight is already ~0)
            v1 = jnp.where(log_alive > -700.0, v1, start)
            return (v1, log_alive, total + jnp.exp(log_alive)), None

        zero = jnp.zeros((), jnp.float64)
        (_, _, total), _ = jax.lax.scan(body, (start + zero, zero, zero), jnp.stack([gammas[:-1], gammas[1:]], axis=1))
        return total

    return jax.vmap(one)(slopes)


class DTSoftFirstPassage(eqx.Module):
    """Objective (b)'s DT surrogate S(K): the soft mean of min(T, N) over M fixed terrains
    (module docstring). Called with x = [K] [s]; closed-form terrain steps."""

    params: WheelParams
    """The wheel on the mean slope γ̄ (the design's; its slope is replaced per step)."""
    phi0: jax.Array
    """φ0 [rad]."""
    theta_dot_star: jax.Array
    """θ̇* at θ = 0 [rad/s]: the DT law's target and every walker's start."""
    slopes: jax.Array
    """(M, N + 1) slopes γ_ik [rad] of the walkers' segments."""
    scale: jax.Array
    """π*² = (m̃(0) θ̇*)²: the margins' unit."""
    tau: jax.Array
    """Temperature τ of σ(margin/(π*² τ)) (dimensionless)."""
    phi_width: jax.Array
    """Corner width of the smooth φ clip [rad]."""

    def steps(self, x) -> jax.Array:
        """Soft min(T_i, N) of every walker: Σ_k Π_{j≤k} (soft step j walks) (shape (M,)).

        Arguments:
            x: [K] [s].

        Returns:
            (M,) values in (0, N).
        """
        K = jnp.asarray(x)[0]
        p = self.params

        def step(v, g0, g1):
            phi = smooth_clip_phi(self.phi0 + K * (v - self.theta_dot_star), p, self.phi_width)
            return exact_terrain_margins(v, phi, eqx.tree_at(lambda w: w.slope, p, g0), g1)

        return _soft_first_passages(step, self.slopes, self.theta_dot_star, p.alpha, self.scale, self.tau)

    def __call__(self, x) -> jax.Array:
        """S(x): the soft mean first passage time over the walkers [steps], at most N.

        Arguments:
            x: [K] [s].

        Returns:
            The surrogate (a scalar).
        """
        return jnp.mean(self.steps(x))


class CTSoftFirstPassage(eqx.Module):
    """Objective (b)'s CT surrogate S(Δc): the soft mean of min(T, N) over M fixed terrains
    (module docstring). Called with x = Δc [s]; integrated terrain steps (:func:`energy_pass`)."""

    design: CTDesign
    """The CT design whose gain is tuned (designed on the mean slope γ̄, not told the terrain)."""
    slopes: jax.Array
    """(M, N + 1) slopes γ_ik [rad] of the walkers' segments."""
    scale: jax.Array
    """θ̇*(0)²: the margins' unit ((rad/s)²)."""
    tau: jax.Array
    """Temperature τ of σ(margin/(θ̇*(0)² τ)) (dimensionless)."""
    n_pass: int = eqx.field(static=True, default=16)
    """Fixed Runge–Kutta steps of each half-step (|Δθ| ≤ α + |γ_{k+1} − γ_k|)."""

    def law(self, x) -> CTDesign:
        """The CT design with k_cheb[:m] += x (as :meth:`CTSoftRecovery.law`)."""
        return _with_cheb(self.design, x)

    def step(self, pol, v, g0, g1):
        """One terrain step of the CT loop from (0, v) on slope ``g0`` to the section on ``g1``.

        As ``control.terrain`` walks it: the pre-impact half on the plant of slope γ_k, the
        impact (eq. 4a, φ = pol at the pre-impact state), θ⁺ = α + γ_{k+1} − γ_k, the post-impact
        half on the plant of slope γ_{k+1}; the law's design parameters stay those of γ̄.

        Arguments:
            pol: the CT policy (``CTTorso``).
            v: θ̇ at θ = 0 [rad/s] (< 0).
            g0: γ_k [rad].
            g1: γ_{k+1} [rad].

        Returns:
            (θ̇ at the next section [rad/s], reach, complete): the margins min E over each half's
            nodes [(rad/s)²] (> 0: that half walks; E continued past a turning point, so a stall
            has a negative margin).
        """
        p = self.design.params
        here = eqx.tree_at(lambda w: w.slope, p, g0)
        there = eqx.tree_at(lambda w: w.slope, p, g1)
        zero, a = jnp.zeros(()), p.alpha
        _, e1 = energy_pass(pol, here, zero, -a, v * v, -1.0, self.n_pass)
        x_minus = jnp.stack([-a, -safe_sqrt(e1[-1])])
        x_plus = reduced_impact_map(x_minus, pol(x_minus, None), here)
        _, e2 = energy_pass(pol, there, x_plus[0] + (g1 - g0), zero, x_plus[1] ** 2, -1.0, self.n_pass)
        return -safe_sqrt(e2[-1]), jnp.min(e1[1:]), jnp.min(e2[1:])

    def steps(self, x) -> jax.Array:
        """Soft min(T_i, N) of every walker: Σ_k Π_{j≤k} (soft step j walks) (shape (M,)).

        Arguments:
            x: (m,) Chebyshev coefficient additions [s].

        Returns:
            (M,) values in (0, N).
        """
        d = self.law(x)
        pol = CTTorso(d)
        step = lambda v, g0, g1: self.step(pol, v, g0, g1)
        return _soft_first_passages(step, self.slopes, d.theta_dot0, d.params.alpha, self.scale, self.tau)

    def __call__(self, x) -> jax.Array:
        """S(x): the soft mean first passage time over the walkers [steps], at most N.

        Arguments:
            x: (m,) Chebyshev coefficient additions [s].

        Returns:
            The surrogate (a scalar).
        """
        return jnp.mean(self.steps(x))


# --- the exact measure ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Measure:
    """An exact measure of a controller: its value and what it was computed from (host numbers)."""

    value: float
    """The number the tuning maximises (objective (a): y_hi [rad/s]; (b): the MFPT [steps])."""
    resolution: float
    """How far the exact value may lie from ``value`` [its unit]: (a) the bisection bracket width;
    (b) the MFPT's change at the chain's last mesh refinement."""
    interval: tuple[float, float] | None = None
    """(a): the recovered interval [y_lo, y_hi] of y at θ = 0 [rad/s]; (b): None."""
    open_ends: tuple[bool, bool] | None = None
    """(a): no failure found on the grid on that side (the end is the grid's edge); (b): None."""
    n_samples: int = 0
    """(a): closed-loop runs behind it; (b): the chain's mesh size (θ̇ nodes × slope bins)."""
    converged: bool = True
    """(b): the chain's mesh refinement met its 2 % rule (False: ``resolution`` is only the last
    refinement's change, not a converged error)."""


def exact_upper_end(engine, theta_dot_star: float, *, y_range: tuple[float, float] = (-3.0, 3.0),
                    n_samples: int = 41, n_bisect: int = 14) -> Measure:
    """Objective (a)'s exact measure: the recovered interval at θ = 0 and its upper end.

    ``analysis.empirical.empirical_roa`` on the one section θ = 0 (grid of ``n_samples`` offsets
    over ``y_range``, then ``n_bisect`` halvings of each end's bracket).

    Arguments:
        engine: a ``ClosedFormEngine`` or ``IntegratedEngine`` (the loop, its N and conv_tol).
        theta_dot_star: θ̇* at θ = 0 [rad/s] (y = θ̇ − θ̇*).
        y_range: the grid's [y_min, y_max] [rad/s].
        n_samples: grid points.
        n_bisect: bisection halvings per end.

    Returns:
        The :class:`Measure` (value y_hi; NaN when y = 0 itself does not recover).
    """
    y = np.linspace(y_range[0], y_range[1], int(n_samples))
    emp = empirical_roa(engine, np.zeros(1), lambda th: theta_dot_star + 0.0 * th, y, n_bisect=int(n_bisect),
                        progress=False)
    lo, hi = (float(v) for v in emp.interval[0])
    res = float(emp.outer[0, 1] - emp.interval[0, 1]) if np.isfinite(emp.outer[0, 1]) else 0.0
    return Measure(value=hi, resolution=res, interval=(lo, hi),
                   open_ends=(bool(emp.open_ends[0, 0]), bool(emp.open_ends[0, 1])), n_samples=int(emp.n_samples))


def dt_roll_back_bound(params: WheelParams, theta_dot_star: float, n_phi: int = 2001) -> tuple[float, float]:
    """An upper bound on the DT loop's y_hi at θ = 0, whatever its gain: the roll-back limit.

    A DT step holds one φ in [γ + ε, π/2 + γ − ε]; from (0, θ̇0), θ̇0 > 0, it rolls back over
    +α (BACKWARD) iff m̃(0)² θ̇0² > 2 (max W on [0, α] − W(0)) (``poincare.exact``), so no start
    above θ̇_lim(φ) = √(2 (max W − W(0)))/m̃(0) recovers at that φ, and every DT law has
    y_hi ≤ max_φ θ̇_lim(φ) − θ̇*. The max is taken on a grid of ``n_phi`` angles (a lower
    estimate of the sup, to the grid's resolution).

    Arguments:
        params: the wheel.
        theta_dot_star: θ̇* at θ = 0 [rad/s].
        n_phi: grid points over the torso range.

    Returns:
        (the bound on y_hi [rad/s], the maximising φ [rad]).
    """
    lo, hi = float(params.slope) + PHI_EPS, float(params.slope) + math.pi / 2 - PHI_EPS
    phis = jnp.linspace(lo, hi, int(n_phi))
    lim = _roll_back_limit(phis, params)
    k = int(jnp.argmax(lim))
    return float(lim[k]) - float(theta_dot_star), float(phis[k])


@jax.jit
def _roll_back_limit(phis, p):
    def one(ph):
        rise = max_potential(jnp.zeros(()), p.alpha, ph, p) - W(0.0, ph, p)
        return safe_sqrt(2 * rise) / reduced_mass(0.0, ph, p)

    return jax.vmap(one)(phis)


# --- problems, driver and result -----------------------------------------------------------------


@dataclass(frozen=True)
class TuningProblem:
    """What :func:`tune` maximises and how the result is checked (host-only)."""

    controller: str
    """"dt" or "ct"."""
    objective: str
    """The objective's name, e.g. "roa_upper_end" (objective (a))."""
    parameter_names: tuple[str, ...]
    """Names of the entries of x (e.g. ("K",), ("dc0", "dc1", "dc2"))."""
    x0: np.ndarray
    """The start: the LQR design's parameters [s]."""
    surrogate: eqx.Module
    """x ↦ S(x), a scalar to maximise (traceable; its arrays are traced, its static fields static)."""
    measure: Callable[[np.ndarray], Measure]
    """x ↦ the exact :class:`Measure` of the controller with parameters x."""
    measure_unit: str
    """The unit of ``Measure.value``."""
    multiplier: Callable[[np.ndarray], float] | None = None
    """x ↦ the loop's local closed-loop multiplier (linear, at the cycle), for the report."""
    settings: dict = field(default_factory=dict)
    """The surrogate's and the measure's settings (reported)."""
    bounds: tuple[np.ndarray, np.ndarray] | None = None
    """Box [lower, upper] that every iterate is projected onto (``optax.projections.projection_box``),
    or None (unconstrained)."""


@eqx.filter_jit
def _value_and_grad(surrogate, x):
    # forward mode: a handful of parameters, and a forward pass through the θ engine (or the
    # closed-form scan) compiles in far less time than a reverse one
    return surrogate(x), jax.jacfwd(surrogate)(x)


def surrogate_gradient(problem: TuningProblem, x) -> tuple[float, np.ndarray]:
    """(S(x), ∇S(x)) of a problem's surrogate (forward mode), compiled once per surrogate structure.

    Arguments:
        problem: the :class:`TuningProblem`.
        x: the parameters [s].

    Returns:
        (value, gradient as numpy).
    """
    v, g = _value_and_grad(problem.surrogate, jnp.asarray(x, jnp.float64))
    return float(v), np.asarray(g, dtype=float)


def gradient_check(problem: TuningProblem, x, step: float = 1e-5) -> dict:
    """The surrogate's gradient (autodiff) against central differences of its value, per entry.

    Arguments:
        problem: the :class:`TuningProblem`.
        x: the point [s].
        step: the difference step h [s].

    Returns:
        {"gradient": autodiff ∇S, "finite_difference": (S(x + h e_i) − S(x − h e_i))/(2h),
        "relative_error": max |Δ| / max(max |∇S|, 1e-12)}.
    """
    x = np.asarray(x, float)
    _, g = surrogate_gradient(problem, x)
    fd = np.zeros_like(x)
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = step
        fd[i] = (surrogate_gradient(problem, x + e)[0] - surrogate_gradient(problem, x - e)[0]) / (2 * step)
    err = float(np.max(np.abs(g - fd)) / max(float(np.max(np.abs(g))), 1e-12))
    return {"gradient": g, "finite_difference": fd, "relative_error": err}


@dataclass(frozen=True)
class TuningResult:
    """A tuned controller beside its LQR start, by the surrogate and by the exact measure."""

    controller: str
    """"dt" or "ct"."""
    objective: str
    """The objective maximised ("roa_upper_end": y_hi of the recovered interval at θ = 0;
    "mfpt": the mean first passage time at the problem's σ)."""
    parameter_names: tuple[str, ...]
    """The tuned parameters (DT: K; CT: dc0… the additions to k(θ)'s Chebyshev coefficients)."""
    parameters_before: np.ndarray
    """The LQR design's parameters [s] (CT: zeros, the additions)."""
    parameters_after: np.ndarray
    """The tuned parameters [s]: the iterate with the best surrogate."""
    surrogate_before: float
    """S at the LQR design (dimensionless, in (0, 1))."""
    surrogate_after: float
    """S at the tuned design."""
    measure_before: float
    """The exact measure of the LQR design (``measure_unit``)."""
    measure_after: float
    """The exact measure of the tuned design."""
    measure_unit: str
    """The unit of the measure ("rad/s" for y_hi, "steps" for the MFPT)."""
    measure_resolution: float
    """The larger resolution of the two measures (:attr:`Measure.resolution`): a change below it is
    no change."""
    measure_converged: bool
    """Both exact measures converged (objective (b): the chain's mesh refinement met its rule)."""
    interval_before: tuple[float, float] | None
    """Objective (a): the LQR design's recovered interval of y at θ = 0 [rad/s] (None for (b))."""
    interval_after: tuple[float, float] | None
    """Objective (a): the tuned design's [rad/s] (None for (b))."""
    open_ends_before: tuple[bool, bool] | None
    """Ends of ``interval_before`` that are the grid's edge (None for (b))."""
    open_ends_after: tuple[bool, bool] | None
    """Ends of ``interval_after`` that are the grid's edge (None for (b))."""
    multiplier_before: float
    """Local closed-loop multiplier of the LQR design (dimensionless; DT: A_true + B_true K,
    CT: the transverse monodromy; nan if the problem gives none)."""
    multiplier_after: float
    """Local closed-loop multiplier of the tuned design."""
    iterations: int
    """Adam iterations run."""
    surrogate_history: np.ndarray
    """S at every iterate (iterations + 1 values, the start first)."""
    parameter_history: np.ndarray
    """The iterates [s] ((iterations + 1, n))."""
    settings: dict
    """The surrogate's and the measure's settings."""
    seconds: float
    """Wall time [s]."""

    @property
    def better(self) -> bool:
        """Is the tuned controller better by the exact measure, by more than its resolution?"""
        return bool(self.measure_after - self.measure_before > self.measure_resolution)

    @property
    def verdict(self) -> str:
        """"better", or "not better" (the exact measure did not improve beyond its resolution)."""
        return "better" if self.better else "not better"

    def report(self) -> dict:
        """The result as a JSON-able dict (``better`` and ``verdict`` included)."""
        out = {f: getattr(self, f) for f in self.__dataclass_fields__}
        out["parameter_names"] = list(self.parameter_names)
        out["better"], out["verdict"] = self.better, self.verdict
        return out


def _check_positive_int(name, v, least=1):
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < least:
        raise RimlessError(f"{name} must be an integer >= {least}, got {v!r}")


def _check_positive(name, v):
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not (math.isfinite(v) and v > 0):
        raise RimlessError(f"{name} must be a finite number > 0, got {v!r}")


def tune(problem: TuningProblem, *, iterations: int = DT_ITERATIONS, learning_rate: float = DT_LEARNING_RATE) -> TuningResult:
    """Maximise ``problem.surrogate`` by Adam from ``problem.x0``; verify by the exact measure.

    Each iteration is one optax Adam step on −S (a compiled value-and-gradient), projected onto
    ``problem.bounds`` when the problem has them; the iterate
    with the largest S is the result (Adam does not decrease monotonically, and beyond the
    stable range of a gain S is flat, so a run that overshoots keeps its best point). Both the
    start and the result are then measured exactly, with the same settings.

    Arguments:
        problem: the :class:`TuningProblem` (e.g. :func:`dt_problem`, :func:`ct_problem`).
        iterations: Adam steps (≥ 1).
        learning_rate: Adam's step size [unit of x, s].

    Returns:
        The :class:`TuningResult`.

    Raises:
        RimlessError: ``iterations`` not an integer ≥ 1, ``learning_rate`` not a finite number
            > 0, or a surrogate that is not finite at the start.
    """
    import optax

    _check_positive_int("iterations", iterations)
    _check_positive("learning_rate", learning_rate)
    t0 = time.perf_counter()
    opt = optax.adam(learning_rate)
    project = (lambda v: v) if problem.bounds is None else (
        lambda v: optax.projections.projection_box(v, *(jnp.asarray(b, jnp.float64) for b in problem.bounds)))
    x = project(jnp.asarray(problem.x0, jnp.float64))  # a start outside the box starts on its edge
    state = opt.init(x)
    xs, vs = [], []
    for k in range(int(iterations) + 1):
        v, g = surrogate_gradient(problem, x)
        if not (math.isfinite(v) and np.all(np.isfinite(g))):
            if k == 0:
                raise RimlessError(f"the {problem.controller} surrogate is not finite at the start x0 = "
                                   f"{np.asarray(problem.x0).tolist()}: check the design and the start window")
            break  # a non-finite iterate ends the run; the best finite one stands
        xs.append(np.asarray(x))
        vs.append(v)
        if k == iterations:
            break
        u, state = opt.update(jnp.asarray(-g), state, x)
        x = project(optax.apply_updates(x, u))
    best = int(np.argmax(vs))
    x_best = xs[best]
    before, after = problem.measure(np.asarray(problem.x0)), problem.measure(x_best)
    mult = problem.multiplier or (lambda _: float("nan"))
    return TuningResult(
        controller=problem.controller, objective=problem.objective, parameter_names=problem.parameter_names,
        parameters_before=np.asarray(problem.x0, float), parameters_after=np.asarray(x_best, float),
        surrogate_before=vs[0], surrogate_after=vs[best], measure_before=before.value, measure_after=after.value,
        measure_unit=problem.measure_unit, measure_resolution=max(before.resolution, after.resolution),
        measure_converged=bool(before.converged and after.converged),
        interval_before=before.interval, interval_after=after.interval,
        open_ends_before=before.open_ends, open_ends_after=after.open_ends,
        multiplier_before=float(mult(np.asarray(problem.x0))), multiplier_after=float(mult(x_best)),
        iterations=len(vs) - 1, surrogate_history=np.asarray(vs), parameter_history=np.stack(xs),
        settings=dict(problem.settings, learning_rate=float(learning_rate)), seconds=time.perf_counter() - t0,
    )


# --- the two problems ----------------------------------------------------------------------------


def _check_window(window, n_starts):
    _check_positive_int("n_starts", n_starts, 2)
    lo, hi = window
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise RimlessError(f"the start window must be finite with lower < upper, got {tuple(window)}")
    return (np.arange(n_starts) + 0.5) / n_starts * (hi - lo) + lo  # cell midpoints


def _check_common(n_steps, conv_tol, tau, tau_conv):
    _check_positive_int("n_steps", n_steps, 2)
    for name, v in (("conv_tol", conv_tol), ("tau", tau), ("tau_conv", tau_conv)):
        _check_positive(name, v)


def _check_measure(y_range, n_samples, n_bisect):
    lo, hi = y_range
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < 0 < hi):
        raise RimlessError(f"y_range must be finite with y_min < 0 < y_max, got {tuple(y_range)}")
    _check_positive_int("n_samples", n_samples, 3)
    _check_positive_int("n_bisect", n_bisect, 0)


def _with_gain(design: DTDesign, K) -> DTDesign:
    return eqx.tree_at(lambda d: d.K, design, jnp.asarray(K, jnp.float64))


def dt_problem(params: WheelParams = WheelParams(), phi0: float | None = None, *, design: DTDesign | None = None,
               n_steps: int = 25, conv_tol: float = 0.05, window: tuple[float, float] = (-1.0, 2.5),
               n_starts: int = 64, tau: float = 0.05, tau_conv: float = 0.25, phi_width: float = 0.01,
               y_range: tuple[float, float] = (-3.0, 3.0), n_samples: int = 41, n_bisect: int = 14) -> TuningProblem:
    """Objective (a) for the DT gain K: closed-form surrogate, closed-form exact measure.

    Arguments:
        params: the wheel.
        phi0: the nominal torso angle φ0 [rad]; None: the nominal gait's.
        design: the DT design to start from (default ``design_dt(params, phi0, n_check=0,
            linearisation="closed_form")``, the paper's method: DLQR on the degree-1 fit);
            when given, its own ``params`` and φ0 are used.
        n_steps: steps per run N, surrogate and exact measure alike.
        conv_tol: convergence tolerance of a recovered run [rad/s].
        window: [y_a, y_b] of the surrogate's starts [rad/s].
        n_starts: M starts (cell midpoints of the window).
        tau: margin temperature τ.
        tau_conv: convergence temperature τ_c.
        phi_width: the smooth φ clip's corner width [rad].
        y_range: the exact measure's grid range [rad/s].
        n_samples: the exact measure's grid points.
        n_bisect: the exact measure's halvings per end.

    Returns:
        The :class:`TuningProblem` (x = [K] [s], forward-mode gradients: one parameter).

    Raises:
        RimlessError: a size below its minimum, a non-positive or non-finite setting, a bad
            window, or a failed DT design.
    """
    _check_common(n_steps, conv_tol, tau, tau_conv)
    _check_positive("phi_width", phi_width)
    _check_measure(y_range, n_samples, n_bisect)
    starts = _check_window(window, n_starts)
    d = design if design is not None else design_dt(params, phi0, n_check=0, linearisation="closed_form")
    p, ts = d.params, float(d.theta_dot_star)
    f = lambda v: jnp.asarray(v, jnp.float64)
    scale = float(reduced_mass(0.0, d.phi0, p) * ts) ** 2
    sur = DTSoftRecovery(p, d.phi0, d.theta_dot_star, f(starts), f(conv_tol), f(scale), f(tau), f(tau_conv),
                         f(phi_width), int(n_steps))

    def measure(x):
        eng = ClosedFormEngine(p, DTTorso(_with_gain(d, float(x[0]))), d.theta_dot_star, f(conv_tol), int(n_steps))
        return exact_upper_end(eng, ts, y_range=y_range, n_samples=n_samples, n_bisect=n_bisect)

    settings = dict(n_steps=int(n_steps), conv_tol=float(conv_tol), start_window=list(map(float, window)),
                    n_starts=int(n_starts), tau=float(tau), tau_conv=float(tau_conv), phi_width=float(phi_width),
                    y_range=list(map(float, y_range)), n_samples=int(n_samples), n_bisect=int(n_bisect),
                    phi0=float(d.phi0), theta_dot_star=ts)
    return TuningProblem(
        controller="dt", objective="roa_upper_end", parameter_names=("K",), x0=np.array([float(d.K)]),
        surrogate=sur, measure=measure, measure_unit="rad/s",
        multiplier=lambda x: float(d.A_true + d.B_true * x[0]), settings=settings,
    )


def ct_problem(params: WheelParams = WheelParams(), phi0: float | None = None, *, design: CTDesign | None = None,
               n_coefficients: int = CT_TUNED_COEFFICIENTS, n_steps: int = 25, conv_tol: float = 0.05,
               window: tuple[float, float] = (-0.5, 2.3), n_starts: int = 16, tau: float = 0.05,
               tau_conv: float = 0.25, y_range: tuple[float, float] = (-3.0, 3.0), n_samples: int = 41,
               n_bisect: int = 14) -> TuningProblem:
    """Objective (a) for the CT gain k(θ): integrated surrogate, integrated exact measure.

    Arguments:
        params: the wheel.
        phi0: the nominal torso angle φ0 [rad]; None: the nominal gait's.
        design: the CT design to start from (default ``design_ct(params, phi0)``, the paper's
            transverse LQR); when given, its own ``params`` and φ0 are used.
        n_coefficients: m, the Chebyshev coefficients of k(θ) tuned (T0 … T_{m−1}).
        n_steps: steps per run N, surrogate and exact measure alike.
        conv_tol: convergence tolerance of a recovered run [rad/s].
        window: [y_a, y_b] of the surrogate's starts [rad/s].
        n_starts: M starts (cell midpoints of the window).
        tau: roll-back margin temperature τ (margin in units of θ̇*(0)²).
        tau_conv: convergence temperature τ_c.
        y_range: the exact measure's grid range [rad/s].
        n_samples: the exact measure's grid points.
        n_bisect: the exact measure's halvings per end.

    Returns:
        The :class:`TuningProblem` (x = Δc [s], forward-mode gradients). The exact measure runs
        the time engine (``analysis.empirical.VALUES_BATCH_CONFIG``), as the ROA study does.

    Raises:
        RimlessError: a size below its minimum, a non-positive or non-finite setting, a bad
            window, or a failed CT design.
    """
    _check_common(n_steps, conv_tol, tau, tau_conv)
    _check_measure(y_range, n_samples, n_bisect)
    starts = _check_window(window, n_starts)
    _check_positive_int("n_coefficients", n_coefficients)
    d = design if design is not None else design_ct(params, phi0)
    if n_coefficients > d.k_cheb.shape[0]:
        raise RimlessError(f"n_coefficients must be <= {d.k_cheb.shape[0]} (the design's Chebyshev series), "
                           f"got {n_coefficients}")
    f = lambda v: jnp.asarray(v, jnp.float64)
    ts = float(d.theta_dot0)
    sur = CTSoftRecovery(d, f(starts), f(conv_tol), f(ts * ts), f(tau), f(tau_conv), int(n_steps))

    def measure(x):
        law = sur.law(f(x))
        eng = IntegratedEngine(ReducedSystem(law.params, CTTorso(law)), law.theta_dot0, f(conv_tol), law.phi0,
                               int(n_steps), VALUES_BATCH_CONFIG)
        return exact_upper_end(eng, ts, y_range=y_range, n_samples=n_samples, n_bisect=n_bisect)

    from rimless_jax.control.ct import linear_multiplier

    settings = dict(n_steps=int(n_steps), conv_tol=float(conv_tol), start_window=list(map(float, window)),
                    n_starts=int(n_starts), tau=float(tau), tau_conv=float(tau_conv), n_coefficients=int(n_coefficients),
                    y_range=list(map(float, y_range)), n_samples=int(n_samples), n_bisect=int(n_bisect),
                    phi0=float(d.phi0), theta_dot_star=ts)
    return TuningProblem(
        controller="ct", objective="roa_upper_end", parameter_names=tuple(f"dc{j}" for j in range(n_coefficients)),
        x0=np.zeros(n_coefficients), surrogate=sur, measure=measure, measure_unit="rad/s",
        multiplier=lambda x: float(linear_multiplier(sur.law(f(x)), True)), settings=settings,
    )


def tune_dt(params: WheelParams = WheelParams(), phi0: float | None = None, *, iterations: int = DT_ITERATIONS,
            learning_rate: float = DT_LEARNING_RATE, **problem_kw) -> TuningResult:
    """Tune the DT gain K for objective (a) (:func:`dt_problem`, then :func:`tune`).

    Arguments:
        params: the wheel.
        phi0: the nominal torso angle φ0 [rad]; None: the nominal gait's.
        iterations: Adam steps.
        learning_rate: Adam's step size [s].
        problem_kw: passed to :func:`dt_problem`.

    Returns:
        The :class:`TuningResult`.

    Raises:
        RimlessError: as :func:`dt_problem` and :func:`tune`.
    """
    _check_positive_int("iterations", iterations)
    _check_positive("learning_rate", learning_rate)
    return tune(dt_problem(params, phi0, **problem_kw), iterations=iterations, learning_rate=learning_rate)


def tune_ct(params: WheelParams = WheelParams(), phi0: float | None = None, *, iterations: int = CT_ITERATIONS,
            learning_rate: float = CT_LEARNING_RATE, **problem_kw) -> TuningResult:
    """Tune the CT gain k(θ) for objective (a) (:func:`ct_problem`, then :func:`tune`).

    Arguments:
        params: the wheel.
        phi0: the nominal torso angle φ0 [rad]; None: the nominal gait's.
        iterations: Adam steps.
        learning_rate: Adam's step size [s].
        problem_kw: passed to :func:`ct_problem`.

    Returns:
        The :class:`TuningResult`.

    Raises:
        RimlessError: as :func:`ct_problem` and :func:`tune`.
    """
    _check_positive_int("iterations", iterations)
    _check_positive("learning_rate", learning_rate)
    return tune(ct_problem(params, phi0, **problem_kw), iterations=iterations, learning_rate=learning_rate)


def dt_mfpt_problem(params: WheelParams = WheelParams(), phi0: float | None = None, *, sigma: float = MFPT_SIGMA,
                    design: DTDesign | None = None, n_walkers: int = 1000, n_steps: int = 300, tau: float = 0.02,
                    phi_width: float = 0.01, seed: int = 0, n_theta_dot: int = 60, dz: float = 1.0,
                    max_levels: int = 4, max_multiplier: float | None = MFPT_MAX_MULTIPLIER) -> TuningProblem:
    """Objective (b) for the DT gain K: the MFPT at slope noise σ (module docstring).

    Arguments:
        params: the wheel on the mean slope γ̄.
        phi0: the nominal torso angle φ0 [rad]; None: the nominal gait's.
        sigma: the slopes' standard deviation σ [rad] (> 0).
        design: the DT design to start from (default ``design_dt(params, phi0, n_check=0)``, the
            one the ``metastability`` command runs); when given, its own ``params`` and φ0 are used.
        n_walkers: M, the surrogate's walkers.
        n_steps: N, the surrogate's steps per walker (a few MFPTs).
        tau: margin temperature τ.
        phi_width: the smooth φ clip's corner width [rad].
        seed: the seed of the walkers' slopes.
        n_theta_dot: the exact measure's coarsest chain mesh (θ̇ nodes).
        dz: its slope bin width [σ].
        max_levels: its most meshes.
        max_multiplier: keep the nominal cycle stable: K is projected onto the gains whose true
            closed-loop multiplier A + B K (``DTDesign.A_true``, ``B_true``) lies in
            [−max_multiplier, max_multiplier]; None: unconstrained. Why: on rough terrain a gain
            that destabilises the nominal cycle can walk far longer by running away to the torso
            clip, a faster gait of its own (σ = 2°: K → −0.71 s, multiplier 2.2, chain MFPT ~5e7
            steps against 5.2 for the LQR gain); that is a different gait, not a tuned controller
            of this one, so it is opt-in.

    Returns:
        The :class:`TuningProblem` (x = [K] [s], objective "mfpt", measure in steps).

    Raises:
        RimlessError: σ not a finite number > 0, a size below its minimum, a non-positive or
            non-finite setting, or a failed DT design.
    """
    from rimless_jax.analysis.metastability import ClosedFormTerrain, markov_mfpt

    _check_positive("sigma", sigma)
    _check_positive_int("n_walkers", n_walkers)
    _check_positive_int("n_steps", n_steps, 2)
    _check_positive_int("n_theta_dot", n_theta_dot, 3)
    _check_positive_int("max_levels", max_levels)
    for name, v in (("tau", tau), ("phi_width", phi_width), ("dz", dz)):
        _check_positive(name, v)
    if max_multiplier is not None:
        _check_positive("max_multiplier", max_multiplier)
    d = design if design is not None else design_dt(params, phi0, n_check=0)
    p, ts = d.params, float(d.theta_dot_star)
    f = lambda v: jnp.asarray(v, jnp.float64)
    z = np.random.default_rng(int(seed)).standard_normal((int(n_walkers), int(n_steps) + 1))
    scale = float(reduced_mass(0.0, d.phi0, p) * ts) ** 2
    sur = DTSoftFirstPassage(p, d.phi0, d.theta_dot_star, f(float(p.slope) + float(sigma) * z), f(scale), f(tau),
                             f(phi_width))

    def measure(x):
        eng = ClosedFormTerrain(p, DTTorso(_with_gain(d, float(x[0]))))
        est = markov_mfpt(eng, float(sigma), float(p.slope), ts, float(p.alpha), n_theta_dot=int(n_theta_dot),
                          dz=float(dz), max_levels=int(max_levels))
        change = est.mesh_change * est.mfpt_steps if math.isfinite(est.mesh_change) else math.inf
        return Measure(value=est.mfpt_steps, resolution=change, n_samples=est.mesh_size, converged=est.converged)

    bounds = None
    if max_multiplier is not None:
        a, b = float(d.A_true), float(d.B_true)
        ends = sorted(((-max_multiplier - a) / b, (max_multiplier - a) / b))
        bounds = (np.array([ends[0]]), np.array([ends[1]]))
    settings = dict(sigma=float(sigma), n_walkers=int(n_walkers), n_steps=int(n_steps), tau=float(tau),
                    phi_width=float(phi_width), seed=int(seed), n_theta_dot=int(n_theta_dot), dz=float(dz),
                    max_levels=int(max_levels), phi0=float(d.phi0), theta_dot_star=ts,
                    max_multiplier=None if max_multiplier is None else float(max_multiplier),
                    K_bounds=None if bounds is None else [float(bounds[0][0]), float(bounds[1][0])])
    return TuningProblem(
        controller="dt", objective="mfpt", parameter_names=("K",), x0=np.array([float(d.K)]), surrogate=sur,
        measure=measure, measure_unit="steps", multiplier=lambda x: float(d.A_true + d.B_true * x[0]),
        settings=settings, bounds=bounds,
    )


def _mc_measure(engine, sigma, mean, start, alpha, walkers, max_steps, seed) -> Measure:
    """The Monte Carlo MFPT as a :class:`Measure`: resolution 2√2 s.e. (two standard errors of the
    difference of two such independent estimates; the before/after runs share their seed, common
    random numbers, so the true error of the difference is smaller), converged iff no walker was
    censored (a censored mean is only a lower bound)."""
    from rimless_jax.analysis.metastability import monte_carlo_mfpt

    est = monte_carlo_mfpt(engine, float(sigma), float(mean), jnp.array([0.0, float(start)]), float(alpha),
                           walkers=int(walkers), max_steps=int(max_steps), seed=int(seed))
    return Measure(value=est.mfpt_steps, resolution=2.0 * math.sqrt(2.0) * est.stderr, n_samples=est.walkers,
                   converged=est.censored == 0)


def ct_mfpt_problem(params: WheelParams = WheelParams(), phi0: float | None = None, *, sigma: float = CT_MFPT_SIGMA,
                    design: CTDesign | None = None, n_coefficients: int = CT_TUNED_COEFFICIENTS,
                    n_walkers: int = 128, n_steps: int = 150, tau: float = 0.02, n_pass: int = 8, seed: int = 0,
                    measure_walkers: int = 4096, measure_max_steps: int = 10_000, measure_seed: int = 1) -> TuningProblem:
    """Objective (b) for the CT gain k(θ): the MFPT at slope noise σ, integrated surrogate, Monte Carlo measure.

    Surrogate (:class:`CTSoftFirstPassage`): M walkers from θ̇*(0) on fixed slope sequences γ̄ + σ z
    (z from ``seed``: common random numbers), each CT terrain step integrated in θ (E = θ̇²,
    ``n_pass`` Dopri5 steps per half-step), soft survival σ(min E/(θ̇*(0)² τ)) of both halves.
    Exact measure: the MFPT of ``measure_walkers`` Monte Carlo walkers (``analysis.metastability``,
    the CT engine of the ``metastability`` command: ``IntegratedTerrain`` on the θ engine) on slopes
    from ``measure_seed`` — terrains the surrogate never saw.
    Why not the Markov chain, as for DT: when this was written the CT chain's mesh refinement took
    minutes to meet the 2 % rule; since its steps' first halves run once per mesh state it meets it
    at σ = 3° on the third mesh in ~33 s (the full ``reproduce``'s metastability stage, 2026-12-21),
    so it could be the measure; the walkers are kept (an unchanged study, on terrains the surrogate
    never saw).

    Arguments:
        params: the wheel on the mean slope γ̄.
        phi0: the nominal torso angle φ0 [rad]; None: the nominal gait's.
        sigma: the slopes' standard deviation σ [rad] (> 0; default 3°: the CT loop walks for
            ~35 steps there, for ~10⁴ at 1.5°).
        design: the CT design to start from (default ``design_ct(params, phi0)``, the paper's
            transverse LQR); when given, its own ``params`` and φ0 are used.
        n_coefficients: m, the Chebyshev coefficients of k(θ) tuned (T0 … T_{m−1}).
        n_walkers: M, the surrogate's walkers.
        n_steps: N, the surrogate's steps per walker (a few MFPTs; S ≤ N).
        tau: margin temperature τ.
        n_pass: Dopri5 steps per half-step of the surrogate.
        seed: the seed of the surrogate's slopes (numpy).
        measure_walkers: the exact measure's walkers (≥ 2).
        measure_max_steps: steps after which a measured walker is censored.
        measure_seed: the seed of the measure's slopes (``jax.random``).

    Returns:
        The :class:`TuningProblem` (x = Δc [s], objective "mfpt", measure in steps, forward-mode
        gradients).

    Raises:
        RimlessError: σ not a finite number > 0, a size below its minimum, a non-positive or
            non-finite setting, or a failed CT design.
    """
    from rimless_jax.analysis.metastability import IntegratedTerrain

    _check_positive("sigma", sigma)
    for name, v, least in (("n_coefficients", n_coefficients, 1), ("n_walkers", n_walkers, 1), ("n_steps", n_steps, 2),
                           ("n_pass", n_pass, 1), ("measure_walkers", measure_walkers, 2),
                           ("measure_max_steps", measure_max_steps, 1)):
        _check_positive_int(name, v, least)
    _check_positive("tau", tau)
    d = design if design is not None else design_ct(params, phi0)
    if n_coefficients > d.k_cheb.shape[0]:
        raise RimlessError(f"n_coefficients must be <= {d.k_cheb.shape[0]} (the design's Chebyshev series), "
                           f"got {n_coefficients}")
    p, ts = d.params, float(d.theta_dot0)
    f = lambda v: jnp.asarray(v, jnp.float64)
    z = np.random.default_rng(int(seed)).standard_normal((int(n_walkers), int(n_steps) + 1))
    sur = CTSoftFirstPassage(d, f(float(p.slope) + float(sigma) * z), f(ts * ts), f(tau), int(n_pass))

    def measure(x):
        eng = IntegratedTerrain(ReducedSystem(p, CTTorso(sur.law(f(x)))))  # the metastability command's
        return _mc_measure(eng, sigma, p.slope, ts, p.alpha, measure_walkers, measure_max_steps, measure_seed)

    from rimless_jax.control.ct import linear_multiplier

    settings = dict(sigma=float(sigma), n_coefficients=int(n_coefficients), n_walkers=int(n_walkers),
                    n_steps=int(n_steps), tau=float(tau), n_pass=int(n_pass), seed=int(seed),
                    measure="montecarlo", measure_walkers=int(measure_walkers),
                    measure_max_steps=int(measure_max_steps), measure_seed=int(measure_seed), phi0=float(d.phi0),
                    theta_dot_star=ts)
    return TuningProblem(
        controller="ct", objective="mfpt", parameter_names=tuple(f"dc{j}" for j in range(n_coefficients)),
        x0=np.zeros(n_coefficients), surrogate=sur, measure=measure, measure_unit="steps",
        multiplier=lambda x: float(linear_multiplier(sur.law(f(x)), True)), settings=settings,
    )


def tune_dt_mfpt(params: WheelParams = WheelParams(), phi0: float | None = None, *, iterations: int = MFPT_ITERATIONS,
                 learning_rate: float = MFPT_LEARNING_RATE, **problem_kw) -> TuningResult:
    """Tune the DT gain K for objective (b) (:func:`dt_mfpt_problem`, then :func:`tune`).

    Arguments:
        params: the wheel on the mean slope γ̄.
        phi0: the nominal torso angle φ0 [rad]; None: the nominal gait's.
        iterations: Adam steps.
        learning_rate: Adam's step size [s].
        problem_kw: passed to :func:`dt_mfpt_problem` (``sigma`` among them).

    Returns:
        The :class:`TuningResult` (measure: the chain's MFPT [steps]).

    Raises:
        RimlessError: as :func:`dt_mfpt_problem` and :func:`tune`.
    """
    _check_positive_int("iterations", iterations)
    _check_positive("learning_rate", learning_rate)
    return tune(dt_mfpt_problem(params, phi0, **problem_kw), iterations=iterations, learning_rate=learning_rate)


def tune_ct_mfpt(params: WheelParams = WheelParams(), phi0: float | None = None, *,
                 iterations: int = CT_MFPT_ITERATIONS, learning_rate: float = CT_LEARNING_RATE,
                 **problem_kw) -> TuningResult:
    """Tune the CT gain k(θ) for objective (b) (:func:`ct_mfpt_problem`, then :func:`tune`).

    Arguments:
        params: the wheel on the mean slope γ̄.
        phi0: the nominal torso angle φ0 [rad]; None: the nominal gait's.
        iterations: Adam steps.
        learning_rate: Adam's step size [s].
        problem_kw: passed to :func:`ct_mfpt_problem` (``sigma`` among them).

    Returns:
        The :class:`TuningResult` (measure: the Monte Carlo MFPT [steps]).

    Raises:
        RimlessError: as :func:`ct_mfpt_problem` and :func:`tune`.
    """
    _check_positive_int("iterations", iterations)
    _check_positive("learning_rate", learning_rate)
    return tune(ct_mfpt_problem(params, phi0, **problem_kw), iterations=iterations, learning_rate=learning_rate)
