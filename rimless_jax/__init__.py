"""rimless_jax: a differentiable simulator and optimiser for the torso-actuated rimless wheel.

Importing the package configures JAX before any array is made:

* float64 (``jax_enable_x64``): every number in this package is double precision;
* synchronous CPU dispatch (``jax_cpu_enable_async_dispatch = False``): a jitted call runs on the
  calling thread. With JAX's default, XLA's CPU client hands every program its cost analysis
  counts at ≥ 1000 flops to a worker thread, which costs a small program (one Poincaré map, one
  Newton step) more than its arithmetic: the unbatched reduced map ran in 21–23 µs synchronously
  and 85–105 µs with the hand-off (benchmarks/README.md, "One unbatched call"). Batched and
  sharded programs run as fast either way, and this package always waits for its results.
  ``RIMLESS_JAX_ASYNC_DISPATCH=1`` leaves JAX's setting alone. Like every JAX CPU-client option it
  acts only if set before the CPU backend starts (the first computation).

It does so without importing JAX (which would cost a second on every ``rimless-jax --help``):
when JAX is already imported, its config is updated directly; when it is not, ``JAX_ENABLE_X64=1``
is put in the environment (child processes inherit it) and a one-shot import hook updates the
config right after JAX itself is imported.

Layering (dependencies point down only)::

    cli          command line
    experiments  the seeds' figures and tables (``rimless-jax reproduce``)
    plotting     plots and animations of simulation results
    design, analysis, control, gait, poincare, simulate
    model        parameters, equations of motion (eq. 1, 2), impact maps (eq. 3, 4), the
                 seeds' numbers (``model.paper``)
"""

import importlib.abc
import importlib.util
import os
import sys


def _configure_jax(jax) -> None:
    """The package's JAX settings (module docstring)."""
    jax.config.update("jax_enable_x64", True)
    if os.environ.get("RIMLESS_JAX_ASYNC_DISPATCH") != "1":
        jax.config.update("jax_cpu_enable_async_dispatch", False)


class _ConfigureJaxOnImport(importlib.abc.MetaPathFinder):
    """Finds nothing itself: wraps the loader of ``jax`` so that ``_configure_jax`` runs once JAX's
    own ``__init__`` has run, then removes itself."""

    def find_spec(self, name, path=None, target=None):
        if name != "jax":
            return None
        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.loader is not None:
            run = spec.loader.exec_module

            def exec_module(module):
                run(module)
                _configure_jax(module)

            spec.loader.exec_module = exec_module
        return spec


if "jax" in sys.modules:
    _configure_jax(sys.modules["jax"])
else:
    os.environ["JAX_ENABLE_X64"] = "1"
    sys.meta_path.insert(0, _ConfigureJaxOnImport())

from rimless_jax.errors import RimlessError  # noqa: E402

__all__ = ["RimlessError"]
__version__ = "0.1.0"
