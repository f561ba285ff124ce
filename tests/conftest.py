import os
import tempfile

import pytest
from hypothesis import settings

import rimless_jax  # noqa: F401  (enables float64)
from rimless_jax.compilation_cache import enable_compilation_cache, prefer_fast_cpu_compiles, prefer_unoptimised_code
from rimless_jax.model import WheelParams

# XLA's classic CPU emitters: compiling is most of the suite's time (set before JAX's CPU backend
# starts; the sharding subprocesses inherit XLA_FLAGS).
prefer_fast_cpu_compiles()
# And no LLVM optimisation of the generated code: the suite compiles ~2500 programs and runs most
# of them once on a few states. Measured 2026-12-21 (2-core AMD EPYC; test_continuation, test_poincare
# and test_gait, alternating, fresh caches): 121 / 128 s at the default level, 111 / 95 s at 0; the
# whole suite 760 s -> 533 s (not alternated; commands in benchmarks/README.md, "Tracing"). Batched run time is 3-4x slower at level 0, which the
# sampling tests pay, and results differ from XLA's default (3) by round-off only (1e-15 in the θ engine's
# maps; 4e-12 in the adaptive time engine's, where a step-size decision can flip): the library
# itself and the benchmarks keep XLA's default (reproduce --quick's workers do not: it is compile-bound).
# An explicit level in XLA_FLAGS wins.
prefer_unoptimised_code()

# One persistent XLA cache for the whole run, shared by the xdist workers (pyproject: -n auto):
# a program that one test compiled is loaded, not compiled again, by the next test (or worker)
# that builds the same program. It is never the user's cache (~/.cache/rimless_jax), which the
# in-process CLI tests would otherwise fill.
os.environ.setdefault("RIMLESS_JAX_CACHE_DIR", os.path.join(tempfile.gettempdir(), f"rimless_jax_tests_xla_{os.getuid()}"))
enable_compilation_cache()
# No exported programs (compilation_cache.ExportedJit) in the suite: an in-process CLI test would
# export every program it runs, and an exported program is a second program beside the jit that
# other tests compiled (measured: +12 s for the `simulate` CLI test once `rollout` was exported);
# tests/test_exported.py switches them on where it tests them.
os.environ["RIMLESS_JAX_NO_EXPORT"] = "1"

# CI runs the property tests on a fixed example sequence, so a red run is reproducible;
# locally they explore new examples (HYPOTHESIS_PROFILE=ci to replay CI's).
settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI") or os.environ.get("HYPOTHESIS_PROFILE") == "ci":
    settings.load_profile("ci")


@pytest.fixture
def params():
    return WheelParams()


@pytest.fixture
def inaccurate_solves(monkeypatch):
    """``patch(module)``: ``module.solve`` runs the real Clarabel solve, then reports cvxpy's
    ``optimal_inaccurate`` wherever it found an optimum (a fake solver status, no big SDP)."""
    from rimless_jax.sos.solve import result_of, solve

    def inaccurate(problem, **options):
        res = solve(problem, **options)
        return result_of("optimal_inaccurate", res.value, res.seconds) if res.solved else res

    return lambda module: monkeypatch.setattr(module, "solve", inaccurate)


@pytest.fixture(autouse=True)
def _no_exported_programs_after_a_test():
    """An in-process CLI test switches exported programs on (as the CLI does for users); every
    other test runs the plain jit, whichever tests ran before it on this worker."""
    yield
    from rimless_jax.compilation_cache import disable_exported_programs

    disable_exported_programs()


@pytest.fixture(autouse=True)
def _xla_flags_restored_after_a_test():
    """An in-process ``main(["roa", "--full", ...])`` asks for host devices in ``XLA_FLAGS``
    (``compilation_cache.prefer_host_devices``); without effect in this process, whose backend is
    up, but inherited by every subprocess a later test on this worker starts. Restored here."""
    before = os.environ.get("XLA_FLAGS")
    yield
    if before is None:
        os.environ.pop("XLA_FLAGS", None)
    else:
        os.environ["XLA_FLAGS"] = before
