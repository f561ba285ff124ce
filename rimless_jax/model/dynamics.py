"""Swing-phase dynamics: the full model, eq. (1), and the reduced model, eq. (2).

Coordinates (paper §2, thesis §4.1): θ is the angle of the stance spoke and φ that of the
torso, both measured from the normal that points *into* the terrain, counter-clockwise
positive; walking left to right means θ̇ < 0. With the stance foot at the origin of the
terrain frame (x down the slope, y along the outward normal),

    hip   = l1 (−sin θ, cos θ),      torso mass = hip + l2 (sin φ, −cos φ),

so φ = γ hangs the torso straight down and φ = π/2 + γ holds it level and forward. The
Lagrangian is

    L = ½(I1 + m_t l1²) θ̇² − m2 l1 l2 cos(θ−φ) θ̇ φ̇ + ½(I2 + m2 l2²) φ̇²
        − m_t g l1 cos(θ−γ) + m2 g l2 cos(φ−γ),

and the torso motor acts between wheel and torso with input map B = [−1, 1]ᵀ.
"""

from __future__ import annotations

import jax.numpy as jnp

from rimless_jax.model.params import WheelParams
from rimless_jax.model.types import Configuration, FullState, Matrix2, Point, ReducedState, Scalar

B = jnp.array([-1.0, 1.0])
"""Input map of eq. (1): the motor torque u acts on the torso and reacts on the wheel."""


def mass_matrix(q: Configuration, p: WheelParams) -> Matrix2:
    """M(q) of eq. (1)."""
    th, ph = q[0], q[1]
    m12 = -p.m2 * p.l1 * p.l2 * jnp.cos(th - ph)
    return jnp.array(
        [[p.I1 + p.m_total * p.l1**2, m12], [m12, p.I2 + p.m2 * p.l2**2]]
    )


def coriolis_matrix(q: Configuration, qd: Configuration, p: WheelParams) -> Matrix2:
    """C(q, q̇) of eq. (1)."""
    s = p.m2 * p.l1 * p.l2 * jnp.sin(q[0] - q[1])
    return s * jnp.array([[0.0, -qd[1]], [qd[0], 0.0]])


def coriolis_vector(q: Configuration, qd: Configuration, p: WheelParams) -> Configuration:
    """C(q, q̇) q̇ of eq. (1), elementwise: m2 l1 l2 sin(θ−φ) (−φ̇², θ̇²).

    The product written out, not ``coriolis_matrix(q, qd, p) @ qd`` (the same floats): under
    ``vmap`` a 2×2 matrix-vector product is a batched dot that XLA's CPU backend does not fuse
    with the rest of the vector field: the batched full map ran ~15 % faster with XLA's default
    emitters, no differently with the classic ones (benchmarks/README.md, "Vector fields").
    """
    s = p.m2 * p.l1 * p.l2 * jnp.sin(q[0] - q[1])
    # (s·(−φ̇, θ̇))·(φ̇, θ̇): the matrix product's rounding, bit for bit
    return (s * jnp.stack([-qd[1], qd[0]])) * jnp.stack([qd[1], qd[0]])


def gravity_vector(q: Configuration, p: WheelParams) -> Configuration:
    """G(q) of eq. (1)."""
    return p.g * jnp.array(
        [-p.m_total * p.l1 * jnp.sin(q[0] - p.slope), p.m2 * p.l2 * jnp.sin(q[1] - p.slope)]
    )


def full_dynamics(x: FullState, u: Scalar, p: WheelParams) -> FullState:
    """ẋ = f(x, u) for x = (θ, φ, θ̇, φ̇): eq. (1) solved for q̈ = M⁻¹(Bu − Cq̇ − G)."""
    q, qd = x[:2], x[2:]
    rhs = B * u - coriolis_vector(q, qd, p) - gravity_vector(q, p)
    # Explicit 2×2 inverse (Cramer): ~3× faster than jnp.linalg.solve under vmap on CPU.
    M = mass_matrix(q, p)
    det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    qdd = jnp.stack([M[1, 1] * rhs[0] - M[0, 1] * rhs[1], M[0, 0] * rhs[1] - M[1, 0] * rhs[0]]) / det
    return jnp.concatenate([qd, qdd])


def reduced_mass(theta: Scalar, phi: Scalar, p: WheelParams) -> Scalar:
    """m̃(q) = I1 + m_t l1² − m2 l1 l2 cos(θ−φ) of eq. (2).

    cos(θ−φ) = cos θ cos φ + sin θ sin φ: the sin θ, cos θ of :func:`reduced_first_integral_potential`
    (same form), so the CT reference's θ̇*(θ), which evaluates both in every field evaluation,
    computes two transcendentals of θ (their derivatives are each other) where its value took four
    distinct ones and its tangent (PFL's rate feed-forward) two more (sin/cos φ0 are loop
    invariants): the batched full map under PFL tracking the CT reference ran 1.04–1.18× faster in
    two runs (benchmarks/bench_field_trig.py; benchmarks/README.md, "Transcendentals per field
    evaluation").
    """
    c_tp = jnp.cos(theta) * jnp.cos(phi) + jnp.sin(theta) * jnp.sin(phi)
    return p.I1 + p.m_total * p.l1**2 - p.m2 * p.l1 * p.l2 * c_tp


def reduced_gravity(theta: Scalar, phi: Scalar, p: WheelParams) -> Scalar:
    """g̃(q) = −m_t g l1 sin(θ−γ) + m2 g l2 sin(φ−γ) of eq. (2)."""
    return -p.m_total * p.g * p.l1 * jnp.sin(theta - p.slope) + p.m2 * p.g * p.l2 * jnp.sin(
        phi - p.slope
    )


def reduced_dynamics(x: ReducedState, phi: Scalar, p: WheelParams, trig=None) -> ReducedState:
    """ẋ for the reduced state x = (θ, θ̇) with the torso angle φ as input, eq. (2).

    m̃ θ̈ + c̃ θ̇ + g̃ = 0 with c̃ = m2 l1 l2 sin(θ−φ) θ̇. It is the sum of the two rows of
    eq. (1) with φ̇ ≡ 0 (the motor torque cancels): the whole robot with the torso locked at
    the absolute angle φ.

    ``trig``: None, or (sin θ, cos θ) of x[0] computed by the caller: then sin/cos(θ−φ) come from
    them and sin φ, cos φ by the difference formulas (the θ engine computes the grid's sin θ, cos θ
    once for a batch that shares it; sin φ, cos φ are loop invariants of a constant-φ or DT phase).
    """
    th, thd = x[0], x[1]
    # g̃ and m̃ in sin/cos of θ−φ and φ−γ, with sin(θ−γ) = sin(θ−φ) cos(φ−γ) + cos(θ−φ) sin(φ−γ):
    # for a constant φ (the constant-φ step, the θ engine's throughput case) sin/cos(φ−γ) are loop
    # invariants, so an integrator evaluates two transcendentals per field instead of three; trig is
    # most of this field's cost (the batched reduced map ran 1.20–1.30× faster in two runs:
    # benchmarks/bench_field_trig.py). reduced_gravity/reduced_mass are the same terms. The
    # products of parameters and of sin/cos(φ−γ) are grouped so that they are invariants too: per
    # evaluation as few flops as eq. (2) as written (XLA's CPU client runs a program whose cost
    # analysis counts < 1000 flops inline, without a hand-off to a worker thread: the unbatched
    # reduced map was just under until the θ grid's shared table put it at 1910, and the package now
    # dispatches synchronously, rimless_jax.runtime; benchmarks/README.md "One unbatched call and XLA's
    # cost analysis").
    if trig is None:
        s_tp, c_tp = jnp.sin(th - phi), jnp.cos(th - phi)
    else:
        (s_t, c_t), s_p, c_p = trig, jnp.sin(phi), jnp.cos(phi)
        s_tp, c_tp = s_t * c_p - c_t * s_p, c_t * c_p + s_t * s_p
    s_pg, c_pg = jnp.sin(phi - p.slope), jnp.cos(phi - p.slope)
    w, k = p.m_total * p.g * p.l1, p.m2 * p.l1 * p.l2
    g_tilde = p.m2 * p.g * p.l2 * s_pg - (w * c_pg) * s_tp - (w * s_pg) * c_tp
    m_tilde = p.I1 + p.m_total * p.l1**2 - k * c_tp
    thdd = -(k * s_tp * (thd * thd) + g_tilde) / m_tilde
    return jnp.array([thd, thdd])


def holding_torque(x: ReducedState, phi: Scalar, p: WheelParams) -> Scalar:
    """Motor torque u that keeps φ constant on the reduced model (second row of eq. 1).

    With φ̇ = φ̈ = 0: u = M21 θ̈ + C21 θ̇ + G2. The motor's mechanical power is
    q̇ᵀ B u = −u θ̇ (it turns relative to the wheel even though φ is fixed).
    """
    th, thd = x[0], x[1]
    thdd = reduced_dynamics(x, phi, p)[1]
    m21 = -p.m2 * p.l1 * p.l2 * jnp.cos(th - phi)
    c21 = p.m2 * p.l1 * p.l2 * jnp.sin(th - phi) * thd
    return m21 * thdd + c21 * thd + p.m2 * p.g * p.l2 * jnp.sin(phi - p.slope)


def lagrangian(q: Configuration, qd: Configuration, p: WheelParams) -> Scalar:
    """The Lagrangian L = K − P of §2.1 (paper's closed form)."""
    return kinetic_energy(q, qd, p) - potential_energy(q, p)


def kinetic_energy(q: Configuration, qd: Configuration, p: WheelParams) -> Scalar:
    """K = ½ q̇ᵀ M(q) q̇."""
    return 0.5 * qd @ mass_matrix(q, p) @ qd


def potential_energy(q: Configuration, p: WheelParams) -> Scalar:
    """P = m_t g l1 cos(θ−γ) − m2 g l2 cos(φ−γ) (hip and torso heights above the foot)."""
    return p.g * (
        p.m_total * p.l1 * jnp.cos(q[0] - p.slope) - p.m2 * p.l2 * jnp.cos(q[1] - p.slope)
    )


def total_energy(x: FullState, p: WheelParams) -> Scalar:
    """Mechanical energy K + P of the full state x = (θ, φ, θ̇, φ̇)."""
    return kinetic_energy(x[:2], x[2:], p) + potential_energy(x[:2], p)


def reduced_first_integral_potential(theta: Scalar, phi: Scalar, p: WheelParams) -> Scalar:
    """W(θ) = ∫ m̃ g̃ dθ in closed form, for constant φ.

    With the angular momentum-like variable π = m̃ θ̇, eq. (2) reads dπ/dt = −g̃ because
    dm̃/dθ θ̇² = c̃ θ̇ (the mass term and its θ-derivative combine). Multiplying by π gives the
    first integral of the reduced swing

        E_r = ½ (m̃ θ̇)² + W(θ),     W'(θ) = m̃(θ) g̃(θ),

    which makes the reduced Poincaré map a closed-form expression (``poincare.exact``).
    With a = I1 + m_t l1², b = m2 l1 l2, A = m_t g l1, c = m2 g l2 sin(φ−γ):

        W = aA cos(θ−γ) + a c θ + bA(−¼ cos(2θ−γ−φ) + ½ θ sin(φ−γ)) − b c sin(θ−φ).
    """
    a = p.I1 + p.m_total * p.l1**2
    b = p.m2 * p.l1 * p.l2
    A = p.m_total * p.g * p.l1
    s_pg = jnp.sin(phi - p.slope)
    c = p.m2 * p.g * p.l2 * s_pg
    gam = p.slope
    # the three cosines/sines of θ by the angle-sum identities, in sin θ and cos θ only (and
    # 2θ: sin 2θ = 2 sin θ cos θ, cos 2θ = cos²θ − sin²θ), as in reduced_mass (see there for why)
    st, ct = jnp.sin(theta), jnp.cos(theta)
    cos_tg = ct * jnp.cos(gam) + st * jnp.sin(gam)  # cos(θ−γ)
    cos_2 = (ct * ct - st * st) * jnp.cos(gam + phi) + 2 * st * ct * jnp.sin(gam + phi)  # cos(2θ−γ−φ)
    sin_tp = st * jnp.cos(phi) - ct * jnp.sin(phi)  # sin(θ−φ)
    return a * A * cos_tg + a * c * theta + b * A * (-0.25 * cos_2 + 0.5 * theta * s_pg) - b * c * sin_tp


def hip_position(theta: Scalar, p: WheelParams) -> Point:
    """Hip position relative to the stance foot, terrain frame (x down-slope)."""
    return p.l1 * jnp.array([-jnp.sin(theta), jnp.cos(theta)])


def torso_position(theta: Scalar, phi: Scalar, p: WheelParams) -> Point:
    """Torso point-mass position relative to the stance foot, terrain frame."""
    return hip_position(theta, p) + p.l2 * jnp.array([jnp.sin(phi), -jnp.cos(phi)])
