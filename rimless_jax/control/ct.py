"""Continuous-time (CT) controller, paper §3.2 and Algorithm 1 (lines 7–14).

The transverse linearisation a(θ), b(θ) (``transverse``) and the periodic Riccati solution
p(θ) (``riccati``) give the gain k(θ) = −b(θ) p(θ)/R and the torso reference

    φ_ref(θ, θ̇) = φ0 + k(θ) (θ̇ − θ̇*(θ)),

applied as a function of the phase θ (so the closed loop is autonomous). k and p are stored
at Chebyshev–Lobatto nodes on [−α, α] and evaluated by their Chebyshev interpolant
(Clenshaw recurrence) inside [−α, α]. Outside (after an impact on a changed slope a stance
starts at θ⁺ = α + Δγ) they are extended *linearly* with the end-point derivative: a
degree-64 polynomial explodes there (k(1.142 α) = 169 instead of ≈ 2.2). The extension is
a ``jnp.where`` (not a clip of θ, whose derivative at ±α — where every phase starts and
ends — is ill-defined and corrupts reverse-mode Poincaré-map Jacobians), continuous in
value and slope at ±α, so jit/vmap/grad-safe. The closed-form θ̇*(θ) extends by itself.

The Riccati jump uses F = ξ_r(φ0), i.e. it treats the impact as uncontrolled (torso at φ0).
With feedback the torso at impact is φ0 + k(−α) x⊥⁻, so the true closed-loop jump is
F_cl = ξ_r + ξ_r'(φ0) θ̇*(−α) k(−α); ``linear_multiplier(closed_loop=True)`` is the true
closed-loop transverse monodromy and ``design_ct`` checks that it is < 1 in magnitude.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from rimless_jax.control.nominal import nominal_theta_dot0, resolve_phi0
from rimless_jax.control.riccati import RiccatiField, periodic_riccati
from rimless_jax.control.torso_range import clip_margin, clip_phi, phi_bounds
from rimless_jax.control.transverse import AbstractTransverseLaw, nominal_theta_dot, transverse_ab
from rimless_jax.errors import RimlessError
from rimless_jax.model.impact import xi_reduced
from rimless_jax.model.params import WheelParams
from rimless_jax.model.types import Gain, ReducedState, Scalar, SeriesCoefficients
from rimless_jax.simulate.policies import TorsoAnglePolicy


def chebyshev_nodes(n: int, half_width: float) -> np.ndarray:
    """Chebyshev–Lobatto nodes on [−w, w], ascending (both ends included).

    Arguments:
        n: number of nodes (≥ 2).
        half_width: w, e.g. α [rad].

    Returns:
        (n,) numpy array −w cos(π k/(n − 1)), k = 0, …, n − 1.
    """
    return -half_width * np.cos(np.pi * np.arange(n) / (n - 1))


CLENSHAW_UNROLL = 4
"""Clenshaw recurrence steps per loop iteration (``clenshaw``)."""


def clenshaw(c: SeriesCoefficients, x: Scalar) -> Scalar:
    """Σ c_k T_k(x) by Clenshaw's recurrence (differentiable, x in [−1, 1]).

    Arguments:
        c: Chebyshev coefficients c_0, …, c_n.
        x: the point(s) in [−1, 1] (an array is evaluated elementwise).

    Returns:
        Σ c_k T_k(x), shaped like ``x``.
    """
    # A lax.scan over the coefficients, not a Python loop: the same arithmetic in the same
    # order, but a few recurrence bodies in the graph instead of n (a degree-64 CT gain unrolled
    # into every Runge–Kutta stage made a reverse-mode θ-engine rollout compile for ~6 min).
    # Unrolled by CLENSHAW_UNROLL: XLA then fuses that many steps into one kernel (one step per
    # loop iteration ran ~2× slower; benchmarks/README.md, "Vector fields").
    c = jnp.asarray(c)
    x = jnp.asarray(x)

    def body(carry, ck):
        b1, b2 = carry
        return (2 * x * b1 - b2 + ck, b1), None

    (b1, b2), _ = jax.lax.scan(body, (jnp.zeros_like(x), jnp.zeros_like(x)), c[:0:-1], unroll=CLENSHAW_UNROLL)
    return x * b1 - b2 + c[0]


def chebyshev_linear_ext(c: SeriesCoefficients, x: Scalar) -> Scalar:
    """Σ c_k T_k(x) on [−1, 1], extended linearly beyond ±1 with the end-point slope.

    Uses T_k(±1) = (±1)^k and T_k'(±1) = (±1)^(k+1) k². Inside (|x| ≤ 1, ends included) the
    value and derivative are the polynomial's; the non-selected polynomial branch is
    evaluated at x = 0 so that it stays finite (no 0·inf in reverse mode).

    Arguments:
        c: Chebyshev coefficients c_0, …, c_n.
        x: the point(s), any real (an array is evaluated elementwise).

    Returns:
        The series inside [−1, 1], c(±1) + c'(±1)(x ∓ 1) outside; shaped like ``x``.
    """
    c = jnp.asarray(c)
    x = jnp.asarray(x)
    k = jnp.arange(c.shape[0])
    alt = jnp.where(k % 2 == 0, 1.0, -1.0)  # (−1)^k
    # the four end values and slopes are sums over the coefficients alone: formed once, then
    # selected per point (a sum per point over an (n_points, n) array cost several times the
    # series itself: benchmarks/README.md, "Vector fields")
    right = x > 0
    end = jnp.where(right, jnp.sum(c, -1), jnp.sum(c * alt, -1))
    slope = jnp.where(right, jnp.sum(c * k * k, -1), -jnp.sum(c * alt * k * k, -1))
    sign = jnp.where(right, 1.0, -1.0)
    inside = jnp.abs(x) <= 1
    poly = clenshaw(c, jnp.where(inside, x, 0.0))
    return jnp.where(inside, poly, end + slope * (x - sign))


class CTDesign(AbstractTransverseLaw):
    """The CT design on the θ grid (Chebyshev–Lobatto nodes over [−α, α]).

    φ_ref = φ0 + k(θ) x⊥ and V = p(θ) x⊥² with k, p from the periodic Riccati equation
    (``nominal_theta_dot``, ``transverse`` and ``phi_ref`` from :class:`AbstractTransverseLaw`;
    ``CTTorso`` clips φ_ref).
    """

    params: WheelParams
    phi0: jax.Array
    theta_dot0: jax.Array
    """θ̇*(0) [rad/s]."""
    theta: jax.Array
    theta_dot_star: jax.Array
    """θ̇*(θ) on the grid [rad/s]."""
    a: jax.Array
    """a(θ) of eq. (10a) [1/s]."""
    b: jax.Array
    """b(θ) of eq. (10b) [rad/s² per rad]."""
    k: jax.Array
    """k(θ) = −b p / R [s]."""
    p: jax.Array
    """Periodic Riccati solution p(θ)."""
    k_cheb: jax.Array
    p_cheb: jax.Array
    jump: jax.Array
    """F = ξ_r(φ0): x⊥⁺ = F x⊥⁻ at the impact with the torso at φ0 (the Riccati's jump; the
    closed-loop jump F_cl is in ``linear_multiplier``)."""
    Q: float = eqx.field(static=True)
    R: float = eqx.field(static=True)
    periods: int = eqx.field(static=True)
    """Riccati periods iterated until periodic."""

    @property
    def alpha(self) -> float:
        """Half the inter-spoke angle α [rad] (the grid is [−α, α])."""
        return self.params.alpha

    def _s(self, theta):
        # No clip (see the module docstring): beyond ±1 the interpolants extend linearly.
        return jnp.asarray(theta) / self.alpha

    def k_at(self, theta: Scalar) -> Gain:
        """The CT gain: Chebyshev interpolant on [−α, α], linear extension outside.

        Arguments:
            theta: the wheel angle θ [rad].

        Returns:
            k(θ) = −b(θ) p(θ)/R [s].
        """
        return chebyshev_linear_ext(self.k_cheb, self._s(theta))

    def p_at(self, theta: Scalar) -> Scalar:
        """The periodic Riccati solution: Chebyshev interpolant on [−α, α], linear extension outside.

        Arguments:
            theta: the wheel angle θ [rad].

        Returns:
            p(θ), the weight of V = p(θ) x⊥².
        """
        return chebyshev_linear_ext(self.p_cheb, self._s(theta))

    def riccati_field(self) -> RiccatiField:
        """The Riccati right-hand side dp/dθ this design solved (§3.2).

        Returns:
            A :class:`~rimless_jax.control.riccati.RiccatiField` with this design's φ0, θ̇*(0),
            parameters and weights.
        """
        f = lambda v: jnp.asarray(v, jnp.float64)
        return RiccatiField(self.phi0, self.theta_dot0, self.params, f(self.Q), f(self.R))

    def linear_multiplier(self, closed_loop: bool = True, n_quad: int = 64) -> Scalar:
        """Monodromy of the linear transverse system (eq. 9) over one period (flow then jump).

        exp(∫ (a + b k) dt) over the stance times the jump; with feedback the jump includes
        the torso offset at impact, F_cl = ξ_r + ξ_r'(φ0) θ̇*(−α) k(−α) (ξ_r of eq. 4). Open
        loop it equals the Floquet multiplier of the constant-φ0 reduced map.

        Arguments:
            closed_loop: with the gain k (True) or k ≡ 0 (False).
            n_quad: Gauss–Legendre nodes of the stance integral (dt = dθ/θ̇*).

        Returns:
            The multiplier λ (dimensionless; |λ| < 1: locally stable).
        """
        x, w = np.polynomial.legendre.leggauss(n_quad)
        th = jnp.asarray(x) * self.alpha
        a, b = jax.vmap(lambda t: transverse_ab(t, self.phi0, self.theta_dot0, self.params))(th)
        gain = jax.vmap(self.k_at)(th) if closed_loop else 0.0 * th
        speed = jax.vmap(self.nominal_theta_dot)(th)
        expo = self.alpha * jnp.sum(jnp.asarray(w) * (a + b * gain) / jnp.abs(speed))
        F = self.jump
        if closed_loop:
            dxi = jax.grad(xi_reduced)(self.phi0, self.params)
            F = F + dxi * self.nominal_theta_dot(-self.alpha) * self.k_at(-self.alpha)
        return F * jnp.exp(expo)


@eqx.filter_jit
def linear_multiplier(design: CTDesign, closed_loop: bool = True) -> Scalar:
    """Jitted ``CTDesign.linear_multiplier`` (64 quadrature nodes).

    Arguments:
        design: the CT design.
        closed_loop: with the gain k (True) or open loop (False).

    Returns:
        The transverse monodromy λ of eq. (9) over one period.
    """
    return design.linear_multiplier(closed_loop)


@eqx.filter_jit
def _grid_values(grid, phi0, thd0, pa):
    a, b = jax.vmap(lambda t: transverse_ab(t, phi0, thd0, pa))(grid)
    return a, b, jax.vmap(lambda t: nominal_theta_dot(t, phi0, thd0, pa))(grid)


def design_ct(
    params: WheelParams = WheelParams(),
    phi0: float | None = None,
    *,
    Q: float = 1.0,
    R: float = 1.0,
    n_grid: int = 65,
    tol: float = 1e-12,
    max_periods: int = 200,
) -> CTDesign:
    """Algorithm 1, CT branch (lines 7–14): transverse linearisation (eq. 8–10) + periodic hybrid
    Riccati (LQR on eq. 9).

    The Riccati jump is F = ξ_r(φ0) (impact treated as uncontrolled, see ``riccati``); the
    design is accepted only if the true closed-loop monodromy (jump F_cl with the torso
    offset at impact, ``linear_multiplier(closed_loop=True)``) has |λ| < 1.

    Arguments:
        params: the wheel.
        phi0: the nominal torso angle φ0 [rad]; None: the nominal gait's (eq. 13 optimum).
        Q: state weight of the cost ∫ (Q x⊥² + R δu²) dt.
        R: input weight.
        n_grid: Chebyshev–Lobatto nodes on [−α, α] (the interpolants have degree n_grid − 1).
        tol: relative tolerance of the periodic Riccati iteration.
        max_periods: most Riccati periods iterated.

    Returns:
        The :class:`CTDesign` (a(θ), b(θ), k(θ) [s], p(θ) on the grid and their interpolants).

    Raises:
        RimlessError: φ0 outside the torso range, no nominal gait at φ0, the Riccati iteration
            fails, or the closed loop is not stable.
    """
    phi0 = resolve_phi0(params, phi0)
    thd0 = nominal_theta_dot0(params, phi0)
    pa = params
    f = lambda v: jnp.asarray(v, jnp.float64)
    grid = f(chebyshev_nodes(n_grid, params.alpha))
    field = RiccatiField(f(phi0), f(thd0), pa, f(Q), f(R))
    F = xi_reduced(f(phi0), pa)
    ps, periods = periodic_riccati(field, F, grid, tol=tol, max_periods=max_periods)
    a, b, thd_grid = _grid_values(grid, f(phi0), f(thd0), pa)
    k = -b * ps / R
    s = np.asarray(grid) / params.alpha
    cheb = lambda v: f(np.polynomial.chebyshev.chebfit(s, np.asarray(v), n_grid - 1))
    design = CTDesign(
        params=pa, phi0=f(phi0), theta_dot0=f(thd0), theta=grid,
        theta_dot_star=thd_grid,
        a=a, b=b, k=k, p=ps, k_cheb=cheb(k), p_cheb=cheb(ps), jump=F, Q=float(Q), R=float(R), periods=periods,
    )
    check_closed_loop(design)
    return design


def check_closed_loop(design: CTDesign) -> float:
    """The true closed-loop transverse monodromy λ (``linear_multiplier(closed_loop=True)``,
    impact jump F_cl included).

    Arguments:
        design: the CT design.

    Returns:
        λ as a Python float.

    Raises:
        RimlessError: |λ| ≥ 1 (the design does not stabilise the gait).
    """
    lam = float(linear_multiplier(design, True))
    if not abs(lam) < 1:
        raise RimlessError(
            f"closed-loop transverse monodromy |lambda| = {abs(lam):.4g} >= 1 (open loop "
            f"{float(linear_multiplier(design, False)):.4g}; Riccati jump F = xi_r = {float(design.jump):.4g}): "
            f"the CT design does not stabilise this gait; try larger Q/R (Q = {design.Q:g}, R = {design.R:g}) "
            "or another phi0"
        )
    return lam


class CTTorso(TorsoAnglePolicy):
    """CT policy for the reduced model: φ = clip(φ0 + k(θ)(θ̇ − θ̇*(θ))) into (γ, π/2 + γ)."""

    design: CTDesign

    def __call__(self, x: ReducedState, ctx) -> Scalar:
        """The torso angle at the reduced state (applied as a function of the phase θ).

        Arguments:
            x: the reduced state (θ, θ̇) [rad, rad/s].
            ctx: unused (the CT law needs no per-step context).

        Returns:
            φ = clip(φ0 + k(θ)(θ̇ − θ̇*(θ))) [rad], into (γ, π/2 + γ).
        """
        return clip_phi(self.design.phi_ref(x), self.design.params)

    def switching(self, x: ReducedState, ctx) -> Scalar:
        """The clip's switching function at x: positive while φ_ref(x) is inside the range.

        Arguments:
            x: the reduced state (θ, θ̇) [rad, rad/s].
            ctx: unused.

        Returns:
            ``clip_margin(φ_ref(x))`` [rad²]; its sign changes where the clip's kink is, which
            the θ engine steps to (``simulate.theta``).
        """
        return clip_margin(self.design.phi_ref(x), self.design.params)

    def sided(self, side: Scalar) -> "CTTorsoBranch":
        """This law on one side of its clip's kink (``simulate.policies``).

        Arguments:
            side: > 0: the unclipped law φ_ref; < 0: the bound φ_ref crosses (constant);
                0: the clipped law itself (may be traced).

        Returns:
            a ``CTTorsoBranch`` (its switching function is this law's).
        """
        return CTTorsoBranch(self.design, jnp.asarray(side))


class CTTorsoBranch(CTTorso):
    """``CTTorso`` with the clip's branch frozen (``CTTorso.sided``): what the θ engine integrates."""

    side: jax.Array

    def __call__(self, x: ReducedState, ctx) -> Scalar:
        """φ on the branch ``side``: φ_ref, the bound nearer φ_ref, or the clipped law (side 0).

        Arguments:
            x: the reduced state (θ, θ̇) [rad, rad/s].
            ctx: unused.

        Returns:
            φ [rad].
        """
        p = self.design.params
        r = self.design.phi_ref(x)
        lo, hi = phi_bounds(p)
        bound = jnp.where(r < 0.5 * (lo + hi), lo, hi)
        return jnp.where(self.side > 0, r, jnp.where(self.side < 0, bound, clip_phi(r, p)))
