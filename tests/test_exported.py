"""Programs kept on disk by ``jax.export`` (``compilation_cache.ExportedJit``): the same numbers as the
plain jit, loaded without tracing in a new process, and every failure falls back to the plain jit."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rimless_jax import compilation_cache as cc
from rimless_jax.model import WheelParams
from rimless_jax.poincare.exact import exact_limit_cycle, walking_boundary

PHI = jnp.asarray(math.radians(18.26))


@pytest.fixture
def exported(tmp_path, monkeypatch):
    monkeypatch.delenv("RIMLESS_JAX_NO_CACHE", raising=False)
    monkeypatch.delenv("RIMLESS_JAX_NO_EXPORT", raising=False)
    folder = cc.enable_exported_programs(tmp_path / "exported")
    yield folder
    cc.disable_exported_programs()


def _same(a, b):
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    assert jax.tree.structure(a) == jax.tree.structure(b) and len(la) == len(lb) > 0
    for x, y in zip(la, lb):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_exported_program_is_the_jit_and_a_new_process_loads_it_without_tracing(exported, monkeypatch):
    p = WheelParams()
    truth = jax.jit(exact_limit_cycle)(PHI, p)
    f = cc.ExportedJit(exact_limit_cycle)
    _same(f(PHI, p), truth)
    assert len(list(exported.glob("*.jaxexport"))) == 1 and len(list(exported.glob("*.out.pkl"))) == 1 and not f._failed
    # a new process: a fresh wrapper with nothing in memory must load the file, never export
    monkeypatch.setattr(jax.export, "export", lambda *a, **k: (_ for _ in ()).throw(AssertionError("traced")))
    g = cc.ExportedJit(exact_limit_cycle)
    _same(g(PHI, p), truth)
    assert not g._failed
    # another torso angle is the same program; another wheel field dtype/shape or function is not
    _same(g(PHI + 0.01, p), jax.jit(exact_limit_cycle)(PHI + 0.01, p))
    monkeypatch.undo()
    h = cc.ExportedJit(walking_boundary)
    _same(h(p), jax.jit(walking_boundary)(p))
    assert len(list(exported.glob("*.jaxexport"))) == 2


def test_corrupt_or_refused_programs_fall_back_to_the_plain_jit(exported, monkeypatch):
    p = WheelParams()
    truth = jax.jit(walking_boundary)(p)
    cc.ExportedJit(walking_boundary)(p)
    for f in exported.glob("*.jaxexport"):
        f.write_bytes(b"not a program")
    g = cc.ExportedJit(walking_boundary)
    _same(g(p), truth)
    assert len(g._failed) == 1
    _same(g(p), truth)  # the failed key is not tried again
    # refused by jax.export (host callbacks): the traced jit answers and a marker stops later tries
    def refuse(fn, **kw):  # as jax.export does: trace, then refuse
        def go(*args):
            fn.trace(*args)
            raise NotImplementedError("serialization of host_callbacks is not yet implemented")
        return go

    monkeypatch.setattr(jax.export, "export", refuse)
    h = cc.ExportedJit(exact_limit_cycle)
    _same(h(PHI, p), jax.jit(exact_limit_cycle)(PHI, p))
    (marker,) = exported.glob("*.refused")
    assert "host_callbacks" in marker.read_text() and not h._failed
    monkeypatch.setattr(jax.export, "export", lambda *a, **k: (_ for _ in ()).throw(AssertionError("tried again")))
    _same(cc.ExportedJit(exact_limit_cycle)(PHI, p), jax.jit(exact_limit_cycle)(PHI, p))
    # a function that fails to trace raises its own error, as the plain jit does
    bad = cc.ExportedJit(lambda x: x[5])  # index out of bounds at trace time
    with pytest.raises(Exception) as e_exported:
        bad(jnp.zeros(2)[:0])
    with pytest.raises(type(e_exported.value)):
        jax.jit(lambda x: x[5])(jnp.zeros(2)[:0])


def test_off_by_default_by_environment_and_for_an_unwritable_folder(tmp_path, monkeypatch):
    cc.disable_exported_programs()
    f = cc.ExportedJit(walking_boundary)
    _same(f(WheelParams()), jax.jit(walking_boundary)(WheelParams()))
    assert not f._programs and not f._failed
    monkeypatch.setenv("RIMLESS_JAX_NO_CACHE", "1")
    assert cc.enable_exported_programs(tmp_path / "x") is None and not (tmp_path / "x").exists()
    monkeypatch.setenv("RIMLESS_JAX_NO_CACHE", "0")
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert cc.enable_exported_programs(blocker / "sub") is None
    cc.disable_exported_programs()


def test_a_lapack_program_is_exported_and_transformed_calls_take_the_jit(exported):
    """A program with LAPACK custom calls (here a linear solve) is exported, not refused, and equals
    the jit; under grad and vmap the wrapper is the plain (differentiable, batchable) jit."""

    def solve(a, b):
        return jnp.linalg.solve(a @ a.T + jnp.eye(3), b)

    a = jnp.arange(9.0).reshape(3, 3) / 7.0
    b = jnp.array([1.0, -2.0, 0.5])
    assert "stablehlo.custom_call @lapack" in jax.jit(solve).lower(a, b).as_text()  # what export refused before
    f = cc.ExportedJit(solve)
    _same(f(a, b), jax.jit(solve)(a, b))
    assert len(list(exported.glob("*.jaxexport"))) == 1 and not list(exported.glob("*.refused"))
    g = jax.grad(lambda v: f(a, v).sum())(b)
    np.testing.assert_allclose(np.asarray(g), np.asarray(jax.grad(lambda v: solve(a, v).sum())(b)), rtol=1e-14)
    _same(jax.vmap(lambda v: f(a, v))(jnp.stack([b, 2 * b])), jax.vmap(lambda v: solve(a, v))(jnp.stack([b, 2 * b])))
    assert len(list(exported.glob("*.jaxexport"))) == 1  # the transformed calls exported nothing


def test_no_export_variable_turns_only_the_exported_programs_off(tmp_path, monkeypatch):
    monkeypatch.delenv("RIMLESS_JAX_NO_CACHE", raising=False)
    monkeypatch.setenv("RIMLESS_JAX_NO_EXPORT", "1")
    assert cc.enable_exported_programs(tmp_path / "x") is None and not (tmp_path / "x").exists()
    monkeypatch.setenv("RIMLESS_JAX_NO_EXPORT", "0")
    assert cc.enable_exported_programs(tmp_path / "x") == tmp_path / "x"
    cc.disable_exported_programs()
