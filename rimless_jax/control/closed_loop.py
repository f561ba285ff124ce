"""Closed-loop simulations (paper §3.3, §4.1–4.2, Fig. 3) and the actual closed-loop cycles.

The reduced-model controllers (DT, CT) produce φ_ref; on the full model (eq. 1) the PFL
torque of eq. (11) tracks it. ``controller="none"`` holds φ_ref ≡ φ0 (the open-loop
nominal gait of Algorithm 1, line 1). Net motor work per step comes from the energy
balance: the motor is the only non-conservative force during the swing and the impact is
passive (eq. 3), so per step

    W_motor = [E(x⁻) − E(x_k)] + [E(x_{k+1}) − E(x⁺)]

with E = K + P in each phase's own foot frame (exact, no extra quadrature; on a cycle over
level ground it equals the kinetic energy lost at impact).
The actual closed-loop cycle is the fixed point of the 3-D full-model section map
y = (φ, θ̇, φ̇) at θ = 0, found by Newton (``poincare.find_limit_cycle``).
"""

from __future__ import annotations


import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from rimless_jax.control.pfl import PFLTorque
from rimless_jax.control.torso_range import PHI_EPS
from rimless_jax.errors import RimlessError
from rimless_jax.model import paper
from rimless_jax.model.dynamics import total_energy
from rimless_jax.model.params import WheelParams
from rimless_jax.poincare.cycles import LimitCycle, find_limit_cycle
from rimless_jax.simulate.policies import ConstantTorso, TorsoAnglePolicy
from rimless_jax.simulate.rollout import Rollout
from rimless_jax.status import Status, status_name
from rimless_jax.simulate.systems import FullSystem
from rimless_jax.results import fields_dict

CONVERGED_TOL = 1e-6
"""``converged``: the section state (φ, θ̇, φ̇) changed by less than this over the last
three steps [rad, rad/s]."""


def paper_initial_state(params: WheelParams) -> jax.Array:
    """(θ, φ, θ̇, φ̇) = (0, π/2 + γ, 1/2, 0) of §4.1 (:data:`~rimless_jax.model.paper.INITIAL_STATE`),
    taken literally: θ̇ = +1/2 rad/s is *backwards* in our (and the paper's) convention (walking
    is θ̇ < 0; the paper's θ̇* < 0), which matches its text "the wheel starts moving in the
    reverse direction". φ is pulled in by ``PHI_EPS`` to lie inside the open range (γ, π/2 + γ)."""
    theta, phi_above_slope, theta_dot, phi_dot = paper.INITIAL_STATE
    return jnp.array([theta, phi_above_slope + float(params.slope) - PHI_EPS, theta_dot, phi_dot])


class BlendToOptimal(TorsoAnglePolicy):
    """Remark 2: deform φ_ref smoothly to the impact-optimal φ* as heel-strike nears.

    φ = (1 − s) φ_ref + s φ*, s = S((θ_on − θ)/(θ_on + α)) with the quintic smoothstep
    S(r) = 6r⁵ − 15r⁴ + 10r³ (C², S(0) = 0, S(1) = 1) for θ from θ_on down to −α, and
    s = 0 for θ ≥ θ_on (so it is φ_ref again after the impact).
    """

    reference: TorsoAnglePolicy
    phi_star: jax.Array
    theta_on: jax.Array
    alpha: float = eqx.field(static=True)

    @property
    def rate_free(self) -> bool:
        """φ is free of θ̇ within a step when the reference's is (``simulate.policies``)."""
        return self.reference.rate_free

    def at_section(self, x):
        return self.reference.at_section(x)

    def switching(self, x, ctx):
        """The reference's kinks. The smoothstep's seam at θ_on is not located: it is C² in φ (C¹ in
        PFL's field, which uses φ̇_ref), a milder loss of order than a kink."""
        return self.reference.switching(x, ctx)

    def sided(self, side):
        """The blend of the reference's branch ``side`` (``simulate.policies``)."""
        return eqx.tree_at(lambda b: b.reference, self, self.reference.sided(side))

    def __call__(self, x, ctx):
        r = jnp.clip((self.theta_on - x[0]) / (self.theta_on + self.alpha), 0.0, 1.0)
        s = r**3 * (10 - 15 * r + 6 * r * r)
        return (1 - s) * self.reference(x, ctx) + s * self.phi_star


def make_reference(controller: str, phi0: float, *, dt=None, ct=None) -> TorsoAnglePolicy:
    """The φ_ref policy for ``controller`` in {"dt", "ct", "none"}."""
    from rimless_jax.control.ct import CTTorso
    from rimless_jax.control.dt import DTTorso

    if controller == "dt":
        return DTTorso(dt)
    if controller == "ct":
        return CTTorso(ct)
    if controller == "none":
        return ConstantTorso(jnp.asarray(phi0, jnp.float64))
    raise RimlessError(f"controller must be one of ct, dt, none; got {controller!r}")


def full_closed_loop(reference: TorsoAnglePolicy, params: WheelParams, *, kp=100.0, kd=20.0,
                     u_max=float("inf")) -> FullSystem:
    """The full model driven by the PFL torque (eq. 11) tracking ``reference``."""
    pa = params
    f = lambda v: jnp.asarray(v, jnp.float64)
    return FullSystem(pa, PFLTorque(reference, pa, f(kp), f(kd), f(u_max)))


def motor_work(steps, params: WheelParams, slopes=None) -> jax.Array:
    """Net motor work per step [J] from the energy balance (full model).

    ``slopes`` (a terrain run, ``terrain_rollout``): step k's pre-impact phase is on slope
    γ_k and its post-impact phase on γ_{k+1}, each phase's energy in its own frame.
    """
    n = steps.x_start.shape[0]
    if slopes is None:
        ga = gb = jnp.broadcast_to(jnp.asarray(params.slope, jnp.float64), (n,))
    else:
        slopes = jnp.asarray(slopes, jnp.float64)
        ga, gb = slopes[:n], slopes[1 : n + 1]
    E = jax.vmap(lambda x, g: total_energy(x, eqx.tree_at(lambda q: q.slope, params, g)))
    return (E(steps.x_pre, ga) - E(steps.x_start, ga)) + (E(steps.x_end, gb) - E(steps.x_post, gb))


class ClosedLoopSummary(eqx.Module):
    """Key numbers of a full-model closed-loop run (:func:`summarize`); what
    ``rimless-jax simulate --json`` prints, with the command's own settings beside."""

    status: str
    """``"walking"``, or the lower-case name of the first failure (:class:`~rimless_jax.status.Status`)."""
    converged: bool
    """Walking for at least 4 steps, and the section state (φ, θ̇, φ̇) changed by less than
    :data:`CONVERGED_TOL` over the last three steps."""
    final_theta_dot: float | None
    """θ̇ at θ = 0 after the last completed step [rad/s]; ``None`` if no step completed."""
    final_section_state: list[float] | None
    """(φ [rad], θ̇ [rad/s], φ̇ [rad/s]) at θ = 0 after the last completed step; ``None`` if none."""
    nominal_theta_dot: float
    """θ̇* at θ = 0 of the nominal gait, for comparison [rad/s]."""
    steps: int
    """Steps completed."""
    motor_work_per_step: float | None
    """Net motor work of the last completed step, from the energy balance (:func:`motor_work`) [J]."""
    section_theta_dot: list[float]
    """θ̇ at θ = 0 after each walking step [rad/s]."""
    period: float | None
    """Duration of the last completed step [s]; ``None`` if none."""

    def report(self) -> dict:
        """The fields as a JSON-able dict, in declaration order."""
        return fields_dict(self)


def summarize(run: Rollout, system: FullSystem, nominal_theta_dot: float, slopes=None) -> ClosedLoopSummary:
    """Key numbers of a full-model run (``rimless-jax simulate --json`` prints them).

    Arguments:
        run: the rollout of ``system``.
        system: the closed-loop ``FullSystem``.
        nominal_theta_dot: θ̇* [rad/s] at θ = 0 of the nominal gait (reported beside).
        slopes: the per-step slopes of a terrain run (for the motor work), else None.

    Returns:
        The :class:`ClosedLoopSummary` of the run.
    """
    st = run.steps
    n_ok = int(run.n_completed)
    y = np.asarray(st.x_end[:, 1:])
    work = np.asarray(motor_work(st, system.params, slopes))
    ok = np.asarray(st.status) == Status.WALKING
    conv = bool(int(run.status) == Status.WALKING and n_ok >= 4
                and np.max(np.abs(np.diff(y[-4:], axis=0))) < CONVERGED_TOL)
    return ClosedLoopSummary(
        status=status_name(int(run.status)),
        converged=conv,
        final_theta_dot=float(y[n_ok - 1, 1]) if n_ok else None,
        final_section_state=y[n_ok - 1].tolist() if n_ok else None,
        nominal_theta_dot=float(nominal_theta_dot),
        steps=n_ok,
        motor_work_per_step=float(work[n_ok - 1]) if n_ok else None,
        section_theta_dot=[float(v) for v in y[ok, 1]],
        period=float(st.t_end[n_ok - 1] - (st.t_end[n_ok - 2] if n_ok > 1 else 0.0)) if n_ok else None,
    )


def actual_cycle(system: FullSystem, y_guess, *, max_iter: int = 30) -> LimitCycle:
    """The closed-loop full-model limit cycle by Newton on the 3-D section map."""
    return find_limit_cycle(system, y_guess=jnp.asarray(y_guess, jnp.float64), max_iter=max_iter)
