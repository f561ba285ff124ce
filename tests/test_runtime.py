"""rimless_jax.runtime: the JAX settings the computing layers apply on import, and the opt-out.

Fresh interpreters (the suite's own process has its backend up): importing ``rimless_jax`` alone
must not import JAX (the CLI's ``--help``); importing ``model.params`` turns the CPU client's async
dispatch off before its first computation, so a single-device jitted call runs inline; the opt-out
keeps JAX's default.
"""

import os
import subprocess
import sys

import pytest

PROBE = """
import sys
import rimless_jax
assert "jax" not in sys.modules, "importing rimless_jax alone imported JAX"
import rimless_jax.model.params
import jax
from jax._src import xla_bridge
x = jax.numpy.ones(3)  # the backend starts here, with the setting in force
print(jax.config.read("jax_enable_x64"), jax.config.read("jax_cpu_enable_async_dispatch"),
      x.dtype, xla_bridge.get_backend().platform)
"""


def _probe(opt_out):
    env = {k: v for k, v in os.environ.items() if k not in ("RIMLESS_JAX_ASYNC_DISPATCH", "JAX_ENABLE_X64")}
    if opt_out is not None:
        env["RIMLESS_JAX_ASYNC_DISPATCH"] = opt_out
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    return out.stdout.split()


@pytest.mark.parametrize("opt_out, async_dispatch", [(None, "False"), ("1", "True"), ("yes", "True"), ("0", "False")])
def test_computing_layers_set_float64_and_synchronous_dispatch_unless_opted_out(opt_out, async_dispatch):
    assert _probe(opt_out) == ["True", async_dispatch, "float64", "cpu"]


def test_jax_imported_first_is_configured_by_the_package_import():
    """The README's example imports JAX first: ``import rimless_jax`` then updates its config directly."""
    code = ("import jax, rimless_jax\nx = jax.numpy.ones(3)\n"
            "print(jax.config.read('jax_cpu_enable_async_dispatch'), x.dtype)")
    env = {k: v for k, v in os.environ.items() if k not in ("RIMLESS_JAX_ASYNC_DISPATCH", "JAX_ENABLE_X64")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "float64"]
