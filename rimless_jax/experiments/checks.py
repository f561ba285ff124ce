"""Independent checks for the report: each compares a result of the library with a truth
that does not share its formulas, and reports the worst residual over a random sample.

* equations of motion (eq. 1) vs Euler–Lagrange of a Lagrangian built from positions;
* the impact maps (eqs. 3–4) vs the angular-momentum laws about the new foot;
* the unforced full swing conserves K + P (the integrator's energy drift);
* the integrated reduced Poincaré map vs its closed-form quadrature;
* the passive wheel (m2 = 0) on a slope vs its textbook closed form;
* IFT gradients of the Newton cycle vs central differences of the closed-form cycle.

The SOS-vs-exact and SOS-inside-empirical checks live in the ``roa`` stage.
"""

from __future__ import annotations

import math
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from rimless_jax.experiments.io import write_json
from rimless_jax.model import (
    WheelParams,
    full_dynamics,
    impact_map,
    paper,
    reduced_impact_map,
    total_energy,
    with_fields,
    xi_reduced,
)
from rimless_jax.model.reference import angular_momenta, euler_lagrange_accelerations
from rimless_jax.poincare import (
    exact_limit_cycle,
    exact_poincare_map,
    find_gait,
    poincare_map,
    solve_limit_cycle,
)
from rimless_jax.simulate import SolverConfig, ZeroTorque, full_system, integrate_swing, reduced_system

@eqx.filter_jit
def _eom_residual(x, u, p):
    qdd = euler_lagrange_accelerations(x[:2], x[2:], u, p)
    return jnp.max(jnp.abs(full_dynamics(x, u, p)[2:] - qdd))


@eqx.filter_jit
def _impact_residuals(x_minus, p):
    """(full impact: both momenta, reduced impact: total momentum), absolute residuals."""
    a = p.alpha
    foot = jnp.array([2 * p.l1 * jnp.sin(a), 0.0])  # new foot in the old terrain frame
    h_minus = angular_momenta(x_minus, foot, p)
    h_plus = angular_momenta(impact_map(x_minus, p), jnp.zeros(2), p)
    xr = jnp.array([x_minus[0], x_minus[2]])
    xr_plus = reduced_impact_map(xr, x_minus[1], p)
    hr_minus = angular_momenta(x_minus.at[3].set(0.0), foot, p)[0]
    hr_plus = angular_momenta(jnp.array([xr_plus[0], x_minus[1], xr_plus[1], 0.0]), jnp.zeros(2), p)[0]
    return jnp.max(jnp.abs(h_plus - h_minus)), jnp.abs(hr_plus - hr_minus)


@eqx.filter_jit
def _energy_drift(x0, p):
    res = integrate_swing(full_system(ZeroTorque(), p), x0, jnp.zeros(()), False, SolverConfig())
    E0 = total_energy(x0, p)
    return jnp.abs(total_energy(res.x_end, p) - E0) / jnp.abs(E0), res.status


@eqx.filter_jit
def _map_error(phi, y, p, config=SolverConfig()):
    y1, step = poincare_map(reduced_system(phi, p), y, config)
    ex = exact_poincare_map(y, phi, p)
    ok = (step.status == 0) & (ex.status == 0)
    return jnp.where(ok, jnp.abs(y1 - ex.theta_dot_next), 0.0), jnp.where(ok, jnp.abs(step.t_end - ex.period), 0.0), ok


def _passive_wheel(gamma: float = 0.08) -> dict:
    p = WheelParams(m2=0.0, slope=gamma)
    m, l, I, g, a = p.m1, p.l1, p.I1, p.g, p.alpha
    J = I + m * l**2
    xi = (I + m * l**2 * math.cos(2 * a)) / J  # angular momentum about the new foot
    w_minus2 = 4 * m * g * l * math.sin(a) * math.sin(gamma) / J / (1 - xi**2)
    w0 = -math.sqrt(w_minus2 - 2 * m * g * l * (math.cos(gamma) - math.cos(a + gamma)) / J)
    cyc = find_gait(0.3, p)  # φ is irrelevant without a torso mass
    return {
        "slope": gamma,
        "theta_dot_closed_form": w0,
        "theta_dot_ours": float(cyc.theta_dot),
        "theta_dot_error": abs(float(cyc.theta_dot) - w0),
        "multiplier_error": abs(complex(cyc.multipliers[0]).real - xi**2),
        "xi_error": abs(float(xi_reduced(0.3, p)) - xi),
    }


def _ift_gradient(p: WheelParams) -> dict:
    """d θ̇*/d(φ, l2, m2) by IFT through Newton vs central differences of the closed form."""
    pa = p

    def newton(phi, l2, m2):
        q = with_fields(pa, l2=l2, m2=m2)
        return solve_limit_cycle(reduced_system(phi, q), jnp.asarray(-1.07)).theta_dot

    args = (jnp.asarray(paper.PHI0), pa.l2, pa.m2)
    g_ift = jax.jit(jax.grad(newton, argnums=(0, 1, 2)))(*args)

    def closed(phi, l2, m2):
        return float(exact_limit_cycle(phi, with_fields(pa, l2=l2, m2=m2)).theta_dot)

    errs = {}
    for i, name in enumerate(("phi", "l2", "m2")):
        h = 1e-6 * max(1.0, abs(float(args[i])))
        up = [float(a) for a in args]
        dn = list(up)
        up[i] += h
        dn[i] -= h
        fd = (closed(*up) - closed(*dn)) / (2 * h)
        errs[name] = {"ift": float(g_ift[i]), "central_difference": fd,
                      "relative_error": abs(float(g_ift[i]) - fd) / abs(fd)}
    return errs


def run(out_dir: str | Path, quick: bool = False) -> dict:
    n = 16 if quick else 128
    rng = np.random.default_rng(0)
    p = WheelParams()

    xs = jnp.asarray(rng.uniform([-0.3, -1.0, -3.0, -3.0], [0.3, 1.5, 3.0, 3.0], (n, 4)))
    us = jnp.asarray(rng.uniform(-5.0, 5.0, n))
    eom = float(jnp.max(jax.vmap(_eom_residual, (0, 0, None))(xs, us, p)))

    xm = xs.at[:, 0].set(-p.alpha).at[:, 2].set(-jnp.abs(xs[:, 2]))
    full_imp, red_imp = jax.vmap(_impact_residuals, (0, None))(xm, p)

    x_sw = jnp.asarray(rng.uniform([0.0, 0.0, -3.0, -2.0], [0.2, 1.0, -1.5, 2.0], (min(n, 32), 4)))
    drift, st = jax.vmap(_energy_drift, (0, None))(x_sw, p)
    drift = float(jnp.max(jnp.where(st == 0, drift, 0.0)))

    phis = jnp.asarray(rng.uniform(0.3, 1.3, n))
    ys = jnp.asarray(rng.uniform(-3.0, -0.9, n))
    e_thd, e_t, ok = jax.vmap(_map_error, (0, 0, None))(phis, ys, p)  # default: the θ engine
    time_engine = SolverConfig(engine="time")
    r_thd, r_t, _ = jax.vmap(lambda a, b: _map_error(a, b, p, time_engine))(phis, ys)

    out = {
        "samples": n,
        "eom_vs_euler_lagrange_max_abs": eom,
        "full_impact_momentum_max_abs": float(jnp.max(full_imp)),
        "reduced_impact_momentum_max_abs": float(jnp.max(red_imp)),
        "unforced_swing_energy_drift_max_rel": drift,
        "map_vs_closed_form_theta_dot_max_abs": float(jnp.max(e_thd)),
        "map_vs_closed_form_period_max_abs": float(jnp.max(e_t)),
        "map_vs_closed_form_theta_dot_max_abs_time_engine": float(jnp.max(r_thd)),
        "map_vs_closed_form_period_max_abs_time_engine": float(jnp.max(r_t)),
        "map_samples_walking": int(jnp.sum(ok)),
        "passive_wheel": _passive_wheel(),
        "ift_gradient_vs_central_difference": _ift_gradient(WheelParams()),
    }
    write_json(Path(out_dir) / "checks.json", out)
    return out
