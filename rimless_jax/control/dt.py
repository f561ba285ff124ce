"""Discrete-time (DT) controller, paper §3.1 and Algorithm 1 (lines 2–6).

The reduced Poincaré map at θ = 0 with the torso angle u = φ − φ0 held for the step is
fitted by eq. (6); its degree-1 part gives the scalar linear system of eq. (7),

    y_{k+1} = A y_k + B u_k,      y = θ̇ − θ̇*,   u = φ − φ0,

and a DLQR gain K (minimising Σ Q y² + R u²) sets once per step at the section

    φ_ref = φ0 + K (θ̇ − θ̇*).

Sign convention: u = +K y (so K = −K_dlqr of MATLAB's ``dlqr``, which returns u = −K y).
The scalar DARE is p = Q + A² p − (A B p)² / (R + B² p) and K = −A B p / (R + B² p).
The exact linearisation (A_true, B_true) = (∂P/∂θ̇, ∂P/∂φ) at the fixed point is taken by
forward-mode autodiff through the integrated map (either engine), beside the fitted one.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from rimless_jax.control.fit import PoincareFit, fit_poincare_map, sample_section
from rimless_jax.control.nominal import nominal_theta_dot0, resolve_phi0
from rimless_jax.control.torso_range import clip_phi
from rimless_jax.errors import RimlessError
from rimless_jax.model.params import WheelParams
from rimless_jax.model.types import Gain, PolyCoefficients, ReducedState, Scalar
from rimless_jax.poincare.exact import exact_limit_cycle, exact_poincare_map
from rimless_jax.poincare.maps import poincare_map
from rimless_jax.simulate.policies import TorsoAnglePolicy
from rimless_jax.simulate.swing import SolverConfig
from rimless_jax.simulate.systems import reduced_system


class DTDesign(eqx.Module):
    """The DT design: fits, exact linearisation, DLQR gain. Numbers are float64 arrays."""

    params: WheelParams
    phi0: jax.Array
    theta_dot_star: jax.Array
    fit1: PoincareFit
    fit2: PoincareFit
    A: jax.Array
    """α_10 of the degree-1 fit."""
    B: jax.Array
    """α_01 of the degree-1 fit [rad/s per rad]."""
    A_true: jax.Array
    """∂P/∂θ̇ at the fixed point (autodiff, integrated map) = the open-loop Floquet multiplier."""
    B_true: jax.Array
    """∂P/∂φ at the fixed point (autodiff, integrated map)."""
    K: jax.Array
    """DLQR gain [s]: u = φ − φ0 = K (θ̇ − θ̇*)."""
    p: jax.Array
    """Scalar DARE solution."""
    Q: float = eqx.field(static=True)
    R: float = eqx.field(static=True)
    integrated_vs_exact: float = eqx.field(static=True, default=float("nan"))
    """max |integrated − closed-form map| over the check samples [rad/s]."""

    @property
    def closed_loop_multiplier_fit(self) -> Scalar:
        """A + B K (the design model's closed-loop multiplier, eq. 7)."""
        return self.A + self.B * self.K

    @property
    def closed_loop_multiplier_true(self) -> Scalar:
        """A_true + B_true K (the true local closed-loop multiplier with the fitted K)."""
        return self.A_true + self.B_true * self.K

    def closed_loop_polynomial(self, fit: PoincareFit) -> PolyCoefficients:
        """The closed-loop section map of a fit (eq. 6) under this design's gain, as a polynomial.

        The fit is re-centred if its centre differs from this design's (θ̇*, φ0).

        Arguments:
            fit: a polynomial Poincaré map (eq. 6), e.g. ``fit2``.

        Returns:
            Ascending coefficients c of y_next(y) = P_fit(θ̇*+y, φ0+K y) − θ̇* = Σ c_i yⁱ,
            y = θ̇ − θ̇* [rad/s] (length ``fit.degree + 1``).
        """
        K = float(self.K)
        dy = float(self.theta_dot_star - fit.theta_dot_star)
        du = float(self.phi0 - fit.phi0)
        out = np.zeros(fit.degree + 1)
        for (i, j), a in zip(fit.exponents, np.asarray(fit.coefficients)):
            # (dy + y)^i (du + K y)^j expanded in y
            term = np.polynomial.polynomial.polymul(
                np.polynomial.polynomial.polypow([dy, 1.0], i), np.polynomial.polynomial.polypow([du, K], j)
            )
            out[: len(term)] += a * term
        out[0] += dy  # fit output is centred on fit.theta_dot_star
        return out


def dlqr_scalar(A: float, B: float, Q: float, R: float) -> tuple[float, float]:
    """Scalar DLQR on y_{k+1} = A y_k + B u_k (eq. 7) in the u = +K y convention.

    The scalar DARE p = Q + A² p − (A B p)² / (R + B² p) and K = −A B p / (R + B² p), minimising
    Σ Q y² + R u².

    Arguments:
        A: α_10, ∂y_next/∂y (dimensionless).
        B: α_01, ∂y_next/∂u [rad/s per rad].
        Q: state weight (> 0).
        R: input weight (> 0).

    Returns:
        (K [s], p): the gain of u = φ − φ0 = K (θ̇ − θ̇*) and the DARE solution.

    Raises:
        RimlessError: (naming A, B, Q, R) the weights are not positive, the pair is not
            stabilisable, the DARE solver fails or |A + B K| ≥ 1.
    """
    if not (Q > 0 and R > 0):
        raise RimlessError(f"DLQR weights must be positive, got Q = {Q}, R = {R}")
    if abs(B) < 1e-12 and abs(A) >= 1:
        raise RimlessError(
            f"the linearised Poincaré map is not stabilisable (A = {A}, B = {B}: B = 0 and |A| >= 1); "
            "choose a phi0 with a stable or actuated gait"
        )
    try:
        p = float(scipy.linalg.solve_discrete_are(np.array([[A]]), np.array([[B]]), np.array([[Q]]), np.array([[R]]))[0, 0])
    except (np.linalg.LinAlgError, ValueError) as e:  # no stabilising solution / non-finite input
        raise RimlessError(
            f"DLQR (scalar DARE) failed for A = {A}, B = {B}, Q = {Q}, R = {R}: {e}; check that the "
            "fitted Poincaré map is finite and stabilisable (B != 0), or refit it on a smaller range"
        ) from None
    if not (math.isfinite(p) and p > 0):
        raise RimlessError(
            f"DLQR (scalar DARE) gave p = {p} for A = {A}, B = {B}, Q = {Q}, R = {R}; check that the "
            "fitted Poincaré map is finite and stabilisable (B != 0), or refit it on a smaller range"
        )
    K = -A * B * p / (R + B * B * p)
    if not abs(A + B * K) < 1:
        raise RimlessError(
            f"DLQR design is not stable: |A + B K| = {abs(A + B * K):.4f} >= 1 (A = {A}, B = {B}, Q = {Q}, "
            f"R = {R}); change Q/R or refit the map"
        )
    return K, p


def check_true_closed_loop(A: float, B: float, A_true: float, B_true: float, K: float) -> float:
    """The true local closed-loop multiplier of the gain K designed on the fit (A, B) of eq. (7).

    Arguments:
        A, B: the fit's linear model (α_10, α_01 [rad/s per rad]).
        A_true, B_true: ∂P/∂θ̇ and ∂P/∂φ [rad/s per rad] of the true map at the fixed point.
        K: the DLQR gain [s].

    Returns:
        A_true + B_true K.

    Raises:
        RimlessError: |A_true + B_true K| ≥ 1.
    """
    lam = A_true + B_true * K
    if not abs(lam) < 1:
        raise RimlessError(
            f"the DT gain K = {K:.4g} designed on the fit (A + B K = {A + B * K:.4g}) does not stabilise the "
            f"true map: A_true + B_true K = {lam:.4g} (A_true = {A_true:.4g}, B_true = {B_true:.4g}); "
            "fit on a smaller theta_dot/phi range around the gait or change Q/R"
        )
    return lam


@eqx.filter_jit
def _map_and_grad(thd, phi, params, config):
    # forward mode on either engine (two tangents: half the compile of a reverse pass through
    # the θ engine's scan, a third of one through the time engine's solves: SolverConfig.autodiff)
    config = config.forward_mode()

    def f(v, ph):
        return poincare_map(reduced_system(ph, params), v, config)[0]

    y1, step = poincare_map(reduced_system(phi, params), thd, config)
    gA, gB = jax.jacfwd(f, argnums=(0, 1))(thd, phi)
    return y1, gA, gB, step.status


@eqx.filter_jit
def _closed_form_derivatives(phi0, params):
    cyc = exact_limit_cycle(phi0, params)
    f = lambda v, ph: exact_poincare_map(v, ph, params).theta_dot_next
    A, B = jax.grad(f, argnums=(0, 1))(cyc.theta_dot, phi0)
    return cyc.theta_dot, cyc.margin, A, B


def closed_form_linearisation(params: WheelParams, phi0: float) -> tuple[float, float, float]:
    """(θ̇*, ∂P/∂θ̇, ∂P/∂φ) of the closed-form constant-φ section map at its cycle (eq. 7's A, B).

    The same quantities as :func:`exact_linearisation`, from ``poincare.exact`` (exact for the
    reduced model at a constant φ, independent of any integrator, and a ~1 s compile instead
    of the integrated map's derivative pass).

    Arguments:
        params: the wheel.
        phi0: the torso angle φ0 [rad] held over the step.

    Returns:
        (θ̇* [rad/s], A = ∂P/∂θ̇ (dimensionless), B = ∂P/∂φ [rad/s per rad]) as floats.

    Raises:
        RimlessError: there is no gait at φ0.
    """
    thd, margin, A, B = _closed_form_derivatives(jnp.asarray(phi0, jnp.float64), params)
    if not float(margin) > 0:
        raise RimlessError(f"no gait at phi0 = {float(phi0):.6g} rad: the wheel stalls (closed-form map)")
    return float(thd), float(A), float(B)


@eqx.filter_jit
def _integrated_batch(thd, phi, params, config):
    return jax.vmap(lambda v, ph: poincare_map(reduced_system(ph, params), v, config)[0])(thd, phi)


def exact_linearisation(params: WheelParams, phi0: float, theta_dot_star: float,
                        config: SolverConfig = SolverConfig()) -> tuple[float, float, float]:
    """(P(θ̇*), ∂P/∂θ̇, ∂P/∂φ) of the integrated section map at (θ̇*, φ0), by autodiff (eq. 7's
    A and B of the true map, not of a fit).

    The map is ``poincare_map`` under ``config`` (the θ engine by default: equal to the
    closed-form constant-φ map to ~1e-15).

    Arguments:
        params: the wheel.
        phi0: the torso angle φ0 [rad] held over the step.
        theta_dot_star: θ̇* at θ = 0 [rad/s].
        config: solver settings of the map.

    Returns:
        (P(θ̇*) [rad/s], A_true = ∂P/∂θ̇ (dimensionless), B_true = ∂P/∂φ [rad/s per rad]) as floats.

    Raises:
        RimlessError: the step from θ̇* does not walk.
    """
    y1, gA, gB, status = _map_and_grad(jnp.asarray(theta_dot_star), jnp.asarray(phi0), params, config)
    if int(status) != 0:
        raise RimlessError("the nominal gait's step does not walk on the integrated model")
    return float(y1), float(gA), float(gB)


DT_FIT_SAMPLES = 4000
"""Samples of the eq. (6) fits of the one DT design (``design_dt``'s default, used by every caller)."""
DT_FIT_SEED = 0
"""Their PRNG seed."""


def design_dt(
    params: WheelParams = WheelParams(),
    phi0: float | None = None,
    *,
    Q: float = 1.0,
    R: float = 1.0,
    theta_dot_range: tuple[float, float] = (-math.pi, 0.0),
    phi_range: tuple[float, float] | None = None,
    n_samples: int = DT_FIT_SAMPLES,
    seed: int = DT_FIT_SEED,
    n_check: int = 8,
    config: SolverConfig = SolverConfig(),
    linearisation: str = "integrated",
) -> DTDesign:
    """Algorithm 1, DT branch (lines 2–6): fit eq. (6) (degrees 1 and 2), DLQR on eq. (7).

    Note (the paper's method, kept): the degree-1 fit is a least-squares plane over the whole
    sample range, and the slopes of a least-squares plane do not depend on where y and u are
    centred, so with the default ranges (A, B) — hence K — are the same for every φ0 (K =
    0.28981 s for Table 1 at φ0 = 16.5°, 18.26° and 28.6°), while the true linearisation
    (A_true, B_true) at the cycle does change with φ0. Narrow ``theta_dot_range``/``phi_range``
    around (θ̇*, φ0) for a local design; :func:`closed_form_linearisation` gives the exact one.

    Fit samples use the closed-form map (exact at constant φ); ``n_check`` of them are re-run
    on the integrated map and the largest disagreement is stored in ``integrated_vs_exact``.
    (A_true, B_true) are the derivatives of the integrated map under ``config``
    (``exact_linearisation``), or with ``linearisation="closed_form"`` of the closed-form
    constant-φ map (``closed_form_linearisation``: the same numbers to ~1e-15 for the reduced
    model, without compiling the integrated map's derivative pass).

    Arguments:
        params: the wheel.
        phi0: the nominal torso angle φ0 [rad]; None: the nominal gait's (eq. 13 optimum).
        Q: state weight of Σ Q y² + R u².
        R: input weight.
        theta_dot_range: sampling range of θ̇ at θ = 0 [rad/s].
        phi_range: sampling range of φ [rad]; None: the paper's (γ, π/2 + γ).
        n_samples: fit samples (uniform random).
        seed: PRNG seed of the samples.
        n_check: samples re-run on the integrated map (0: none).
        config: solver settings of the integrated map.
        linearisation: "integrated" (default) or "closed_form": where (A_true, B_true) come from.

    Returns:
        The :class:`DTDesign` (fits, A, B, A_true, B_true, K [s], p).

    Raises:
        RimlessError: an unknown ``linearisation``, φ0 outside the torso range or without a
            gait, too few walking samples for a fit, a failed DLQR, or a fit or true
            closed-loop multiplier (A + B K, A_true + B_true K) of magnitude ≥ 1.
    """
    if linearisation not in ("integrated", "closed_form"):
        raise RimlessError(f"linearisation must be 'integrated' or 'closed_form', got {linearisation!r}")
    phi0 = resolve_phi0(params, phi0)
    thd_star = nominal_theta_dot0(params, phi0)
    g = float(params.slope)
    phi_range = phi_range if phi_range is not None else (g, g + math.pi / 2)
    pa = params
    thd, phi, nxt, status = sample_section(pa, theta_dot_range, phi_range, n_samples, seed)
    fit1 = fit_poincare_map(thd, phi, nxt, status, 1, thd_star, phi0)
    fit2 = fit_poincare_map(thd, phi, nxt, status, 2, thd_star, phi0)
    A, B = fit1.coefficient(1, 0), fit1.coefficient(0, 1)
    K, p = dlqr_scalar(A, B, Q, R)
    if linearisation == "integrated":
        _, A_true, B_true = exact_linearisation(params, phi0, thd_star, config)
    else:
        _, A_true, B_true = closed_form_linearisation(params, phi0)
    check_true_closed_loop(A, B, A_true, B_true, K)
    err = float("nan")
    if n_check > 0:
        ok = np.flatnonzero(status == 0)[:n_check]
        integ = np.asarray(_integrated_batch(jnp.asarray(thd[ok]), jnp.asarray(phi[ok]), pa, config))
        err = float(np.max(np.abs(integ - nxt[ok])))
    f = lambda v: jnp.asarray(v, jnp.float64)
    return DTDesign(
        params=pa, phi0=f(phi0), theta_dot_star=f(thd_star), fit1=fit1, fit2=fit2, A=f(A), B=f(B),
        A_true=f(A_true), B_true=f(B_true), K=f(K), p=f(p), Q=float(Q), R=float(R), integrated_vs_exact=err,
    )


def dt_torso_angle(theta_dot: Scalar, K: Gain, phi0: Scalar, theta_dot_star: Scalar, params: WheelParams) -> Scalar:
    """The DT law of eq. (7) at the section: the torso angle held for the next step.

    Arguments:
        theta_dot: θ̇ at θ = 0 at the start of the step [rad/s].
        K: the DT gain [s] (u = φ − φ0 = K (θ̇ − θ̇*)).
        phi0: the nominal torso angle φ0 [rad].
        theta_dot_star: the nominal gait's θ̇* at θ = 0 [rad/s].
        params: the wheel (its slope bounds the clip).

    Returns:
        φ_ref = clip(φ0 + K (θ̇ − θ̇*)) [rad] (``control.torso_range.clip_phi``); traceable and
        differentiable in every argument (the gain K included).
    """
    return clip_phi(phi0 + K * (theta_dot - theta_dot_star), params)


class DTTorso(TorsoAnglePolicy):
    """DT policy: φ_ref = φ0 + K(θ̇ − θ̇*) set at the section and held for the whole step.

    ``at_section`` takes the reduced state (θ, θ̇); φ_ref is clipped to
    [γ + ε, π/2 + γ − ε] (ε = 1e-6 rad), the range the papers allow for the torso.
    """

    design: DTDesign
    rate_free = True  # φ is the section's φ_ref for the whole step (simulate.policies)

    def at_section(self, x: ReducedState) -> Scalar:
        """The step's torso angle, set once at the section (eq. 7's u_k = K y_k).

        Arguments:
            x: the reduced state (θ, θ̇) at the start of the step [rad, rad/s].

        Returns:
            φ_ref = clip(φ0 + K (θ̇ − θ̇*)) [rad].
        """
        d = self.design
        return dt_torso_angle(x[1], d.K, d.phi0, d.theta_dot_star, d.params)

    def __call__(self, x: ReducedState, ctx: Scalar) -> Scalar:
        """The torso angle during the step: the one set at the section.

        Arguments:
            x: the reduced state (unused: φ is held for the step).
            ctx: φ_ref from :meth:`at_section` [rad].

        Returns:
            ``ctx`` [rad].
        """
        return ctx
