"""rimless_jax: a differentiable simulator and optimiser for the torso-actuated rimless wheel.

Importing the package switches JAX to float64 (``jax_enable_x64``) before any array is made:
every number in this package is double precision. It does so without importing JAX (which would
cost a second on every ``rimless-jax --help``): when JAX is not imported yet, ``JAX_ENABLE_X64=1``
is put in the environment, which JAX reads when it is imported (child processes inherit it);
when JAX is already imported, its config is updated directly. The package's computing layers run
JAX's CPU dispatch synchronously (``rimless_jax.runtime``: why, and how to opt out).

Layering (dependencies point down only)::

    cli          command line
    experiments  the seeds' figures and tables (``rimless-jax reproduce``)
    plotting     plots and animations of simulation results
    design, analysis, control, gait, poincare, simulate
    model        parameters, equations of motion (eq. 1, 2), impact maps (eq. 3, 4), the
                 seeds' numbers (``model.paper``)
"""

import os
import sys

if "jax" in sys.modules:
    import rimless_jax.runtime  # noqa: F401  (JAX's config, updated now)
else:
    os.environ["JAX_ENABLE_X64"] = "1"

from rimless_jax.errors import RimlessError  # noqa: E402

__all__ = ["RimlessError"]
__version__ = "0.1.0"
