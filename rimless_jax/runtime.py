"""The JAX settings this package runs under, applied when its computing layers are imported.

* float64 (``jax_enable_x64``): every number in this package is double precision (the package's
  ``__init__`` also sets ``JAX_ENABLE_X64=1`` in the environment before JAX is imported, so child
  processes inherit it);
* synchronous CPU dispatch (``jax_cpu_enable_async_dispatch = False``): a jitted call runs on the
  calling thread. With JAX's default, XLA's CPU client hands every program its cost analysis
  counts at ≥ 1000 flops to a worker thread, which costs a small program (one Poincaré map, one
  Newton step) more than its arithmetic: the unbatched reduced map took 23.6 µs synchronously
  against 34.8–35.5 µs with the hand-off (``python benchmarks/bench_dispatch.py 2``, 2026-12-22;
  benchmarks/README.md, "The θ grid's trigonometry, shared by a batch"); batched and sharded programs
  run as fast either way, and this package always waits for its results. JAX applies the option to
  single-device programs only. ``RIMLESS_JAX_ASYNC_DISPATCH=1`` (or ``true``, ``yes``) leaves JAX's
  setting alone, including one the user made before importing the package (which is overridden
  otherwise).

It is a process-wide JAX option and, like every CPU-client option, acts only if set before the
CPU backend starts (the first array, computation or ``jax.devices()``; after it ``jax.config.read``
reports the value set, not the client's mode): ``model.params`` and ``numerics`` import this module,
and so does the package's ``__init__`` when JAX is already imported (a script that computed with
JAX before importing rimless_jax keeps its dispatch mode).
"""

import os

import jax


def configure() -> None:
    """Apply the settings above (idempotent)."""
    jax.config.update("jax_enable_x64", True)
    if os.environ.get("RIMLESS_JAX_ASYNC_DISPATCH", "").strip().lower() not in ("1", "true", "yes"):
        try:
            jax.config.update("jax_cpu_enable_async_dispatch", False)
        except (AttributeError, KeyError):  # a JAX without the option: its default stays
            pass


configure()
