"""Jacobians of the full PFL + CT section map where the field jumps (the CT reference's rate at its clip).

    python benchmarks/check_pfl_jacobians.py

At a start whose phase reaches the clip, the 3×3 Jacobian by forward mode on the θ engine (kinks
located, with their implicit-function tangent) and by reverse mode on the time engine (rtol = atol
= 1e-13), each against central differences (h = 1e-5) of its own map. 2026-12-20: θ engine
rel 3e-8 (FD-limited); time engine rel 0.48 while one adaptive solve crossed the jump (diffrax
differentiates through the steps, with no saltation term without an event there), 1.0e-7 / 5.3e-8
(lanes 1 / 6, FD-limited) since the time engine ends a solve at each zero of the policy's
switching function and restarts on the other branch (``simulate.swing.integrate_swing``).
"""
import numpy as np

import jax
import jax.numpy as jnp

from rimless_jax.control.ct import CTTorso, design_ct  # (the package import enables float64)
from rimless_jax.control.pfl import PFLTorque
from rimless_jax.model import WheelParams, paper
from rimless_jax.poincare import poincare_map
from rimless_jax.simulate import SolverConfig, full_system

p = WheelParams()
d = design_ct(p, paper.PHI0)
system = full_system(PFLTorque(CTTorso(d), p), p)
rng = np.random.default_rng(0)  # the states of check_ct_kink_accuracy.py; lanes 1 and 6 reach the clip
ys = np.stack([paper.PHI0 + rng.uniform(-0.05, 0.05, 64), float(d.theta_dot0) + rng.uniform(-2.5, 0.5, 64),
               rng.uniform(-0.3, 0.3, 64)], 1)
for name, cfg, jac in (("theta engine, jacfwd", SolverConfig(engine="theta"), jax.jacfwd),
                       ("time engine (1e-13), jacrev", SolverConfig(engine="time", rtol=1e-13, atol=1e-13), jax.jacrev)):
    f = jax.jit(lambda y: poincare_map(system, y, cfg)[0])
    J = jax.jit(jac(lambda y: poincare_map(system, y, cfg)[0]))
    for lane in (1, 6):
        y0 = jnp.asarray(ys[lane])
        fd = np.stack([(np.asarray(f(y0 + 1e-5 * e)) - np.asarray(f(y0 - 1e-5 * e))) / 2e-5 for e in np.eye(3)], 1)
        err = np.abs(np.asarray(J(y0)) - fd).max()
        print(f"{name:<30} lane {lane}: max |J - FD| {err:.2e}  rel {err / np.abs(fd).max():.2e}")
