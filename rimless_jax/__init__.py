"""rimless_jax: a differentiable simulator and optimiser for the torso-actuated rimless wheel.

Importing the package switches JAX to float64 (``jax_enable_x64``) before any array is
made: every number in this package is double precision.

Layering (dependencies point down only)::

    model      parameters, equations of motion (eq. 1, 2), impact maps (eq. 3, 4)
    simulate   event-aware hybrid integration with diffrax, n-step rollouts
    poincare   Poincaré maps (numerical and exact), limit cycles, walking boundary
    cli        command line
"""

import jax

jax.config.update("jax_enable_x64", True)

from rimless_jax.errors import RimlessError  # noqa: E402

__all__ = ["RimlessError"]
__version__ = "0.1.0"
