"""A persistent XLA compilation cache, so a repeated command does not compile again; traced programs
kept on disk (``jax.export``), so it does not trace again either; faster CPU compiles.

Compiling the jitted maps and Newton solves is most of a cold command's time on a small CPU
machine; JAX can keep the compiled executables on disk. The CLI and ``reproduce`` switch it on.

Location: ``$RIMLESS_JAX_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/rimless_jax/xla`` (``~/.cache``
when XDG_CACHE_HOME is unset). Opt out with ``RIMLESS_JAX_NO_CACHE=1``.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import pickle
from pathlib import Path

_log = logging.getLogger(__name__)

MIN_COMPILE_SECONDS = 0.0
"""Only executables that took at least this long to compile are written (small ones are cheap)."""


def default_cache_dir() -> Path:
    """``$RIMLESS_JAX_CACHE_DIR``, or ``$XDG_CACHE_HOME/rimless_jax/xla`` (``~/.cache/...``)."""
    if os.environ.get("RIMLESS_JAX_CACHE_DIR"):
        return Path(os.environ["RIMLESS_JAX_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "rimless_jax" / "xla"


def enable_compilation_cache(path: str | Path | None = None) -> Path | None:
    """Point JAX's persistent compilation cache at ``path`` (default :func:`default_cache_dir`).

    Arguments:
        path: the cache folder; created if missing.

    Returns:
        The folder in use, or None when the cache is off (``RIMLESS_JAX_NO_CACHE=1``) or could
        not be set up; the reason is logged (a command then runs uncached, never fails for it).
    """
    if os.environ.get("RIMLESS_JAX_NO_CACHE", "").strip() not in ("", "0"):
        return None
    folder = Path(path) if path is not None else default_cache_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        import jax

        jax.config.update("jax_compilation_cache_dir", str(folder))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_SECONDS)
    except (OSError, AttributeError, ValueError) as err:  # unwritable folder, or an older JAX
        _log.warning("rimless_jax: persistent compilation cache off (%s: %s)", type(err).__name__, err)
        return None
    return folder


CLASSIC_CPU_EMITTERS = "--xla_cpu_use_fusion_emitters=false"
"""XLA flag: the CPU backend's classic emitters instead of its fusion emitters (jaxlib's default)."""


def _add_xla_flag(flag: str) -> bool:
    """Append ``flag`` (``--name=value``) to ``XLA_FLAGS`` unless ``XLA_FLAGS`` already names it."""
    flags = os.environ.get("XLA_FLAGS", "")
    if flag.split("=")[0].lstrip("-") in flags:
        return False
    os.environ["XLA_FLAGS"] = f"{flags} {flag}".strip()
    return True


def prefer_fast_cpu_compiles() -> bool:
    """Ask XLA's CPU backend for its classic emitters (:data:`CLASSIC_CPU_EMITTERS`), which compile faster.

    On this project's programs the classic emitters compile 15-35% faster (a cold ``rimless-jax
    cycle`` 7.2 -> 6.0 s, the test suite's XLA compile time 755 -> 439 s) at equal run time
    within the noise and the same IEEE arithmetic (no fast-math either way): benchmarks/README.md,
    "Compile time and XLA's CPU emitters". The CLI and the test suite call this; a library user may.
    It only sets ``XLA_FLAGS``, so it acts only if called before JAX's CPU backend starts (the
    first computation), and an explicit ``xla_cpu_use_fusion_emitters`` in ``XLA_FLAGS`` wins.

    Returns:
        True if the flag was added to ``XLA_FLAGS``, False if ``XLA_FLAGS`` already chose.
    """
    return _add_xla_flag(CLASSIC_CPU_EMITTERS)


HOST_DEVICES = "--xla_force_host_platform_device_count"
"""XLA flag: how many JAX devices the CPU platform presents (1 by default)."""


def usable_cores() -> int:
    """CPU cores this process may run on (its affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not on Linux
        return os.cpu_count() or 1


MAX_HOST_DEVICES = 8
""":func:`prefer_host_devices` presents at most this many (measured on 2 cores only; the affinity
mask may count cores a container's CPU quota does not give it)."""


def prefer_host_devices(count: int | None = None) -> bool:
    """Present the CPU as ``count`` JAX devices (default :func:`usable_cores`, at most
    :data:`MAX_HOST_DEVICES`), so that
    ``analysis.batch.batch_apply`` shards a batch over them: for long sampling runs on a CPU.

    One XLA CPU program kept ~1.35 of 2 cores busy (its own intra-op threads; process CPU over wall time,
    measured ad hoc); sharded over two
    host devices the full model's 3-D ROA study (CT, 1e5 samples) ran 113.7 → 74.1 s
    (``benchmarks/bench_full_roa.py``, benchmarks/README.md "Full-model 3-D ROA"). A compile-bound
    command gets slower (the default ``rimless-jax roa``: 23 → 26-27 s), so the CLI asks for it only
    for ``roa --full`` (whose reduced-model study, run first, then pays those seconds too). Results differ from one device's by round-off only (``batch_apply``). Like
    :func:`prefer_fast_cpu_compiles` it only sets ``XLA_FLAGS``: it acts only if called before JAX's
    CPU backend starts, and a device count already in ``XLA_FLAGS`` wins.

    Arguments:
        count: host devices (None: the usable cores); fewer than 2 leaves ``XLA_FLAGS`` alone.

    Returns:
        True if the flag was added to ``XLA_FLAGS``.

    Raises:
        RimlessError: ``count`` neither None nor an integer.
    """
    if count is not None and (isinstance(count, bool) or not isinstance(count, int)):
        from rimless_jax.errors import RimlessError

        raise RimlessError(f"prefer_host_devices: count must be None or an integer, got {count!r}")
    n = min(usable_cores(), MAX_HOST_DEVICES) if count is None else count
    return n >= 2 and _add_xla_flag(f"{HOST_DEVICES}={n}")


UNOPTIMISED_CPU_CODE = "--xla_backend_optimization_level=0"
"""XLA flag: no LLVM optimisation of the generated code (XLA's default level is 3: jaxlib 0.10's
``CompileOptions``)."""


def prefer_unoptimised_code() -> bool:
    """Ask XLA for :data:`UNOPTIMISED_CPU_CODE`: for runs whose time is compiling, not running.

    The test suite (760 -> 533 s against level 2) and ``rimless-jax reproduce --quick`` (84.1 / 83.5
    -> 70.1 / 71.6 s against XLA's default, alternating) compile many programs and run each on a few
    states; batched run time is 3-4x slower, and results differ by round-off only (1e-15 in the θ
    engine's maps, 4e-12 in the adaptive time engine's, where a step-size decision can flip:
    tests/test_theta_engine.py checks the maps under XLA's default). Like
    :func:`prefer_fast_cpu_compiles` it only sets ``XLA_FLAGS`` (inherited by spawned workers): it
    acts only if called before JAX's CPU backend starts (the first computation), and an explicit
    level in ``XLA_FLAGS`` wins. benchmarks/README.md, "Tracing" and "reproduce --quick without LLVM
    optimisation".

    Returns:
        True if the flag was added to ``XLA_FLAGS``, False if ``XLA_FLAGS`` already chose.
    """
    return _add_xla_flag(UNOPTIMISED_CPU_CODE)


@contextlib.contextmanager
def unoptimised_code_in(quick: bool = True):
    """:func:`prefer_unoptimised_code` for the block when ``quick``, ``XLA_FLAGS`` restored after it:
    processes started inside (``reproduce``'s stage workers) inherit the flag, later ones do not.

    In this process the level is XLA's, read once when JAX's CPU backend starts: if that happens
    inside the block, the process compiles at level 0 from then on (the CLI: it exits after the
    run); if it happened before, the block changes nothing here."""
    before = os.environ.get("XLA_FLAGS")
    if quick:
        prefer_unoptimised_code()
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("XLA_FLAGS", None)
        else:
            os.environ["XLA_FLAGS"] = before


_EXPORT_DIR: Path | None = None


def enable_exported_programs(path: str | Path | None = None) -> Path | None:
    """Keep the programs of :class:`ExportedJit` functions on disk in ``path`` (default
    :func:`default_cache_dir`/exported): a repeated command skips tracing and lowering them.

    JAX's compilation cache keeps executables, not traces: a warm ``rimless-jax cycle`` still
    spent ~1.2 s of its ~2.3 s tracing and lowering Newton's program. With this on, the first call
    of each program exports it (``jax.export``: serialized StableHLO, plus a pickled skeleton of
    its output pytree) and later processes deserialize it (~2 ms) and call it; XLA's cache then
    supplies the executable. The CLI switches it on; a library user may. Off with
    ``RIMLESS_JAX_NO_CACHE=1``, like the compilation cache, or alone with ``RIMLESS_JAX_NO_EXPORT=1``
    (the test suite: an exported program is a second program beside the jit other tests compiled).

    Arguments:
        path: the folder; created if missing.

    Returns:
        The folder in use, or None when off or not writable (logged; calls then trace as usual).
    """
    global _EXPORT_DIR
    if any(os.environ.get(v, "").strip() not in ("", "0") for v in ("RIMLESS_JAX_NO_CACHE", "RIMLESS_JAX_NO_EXPORT")):
        _EXPORT_DIR = None
        return None
    folder = Path(path) if path is not None else default_cache_dir() / "exported"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        _log.warning("rimless_jax: exported programs off (%s: %s)", type(err).__name__, err)
        folder = None
    _EXPORT_DIR = folder
    return folder


def disable_exported_programs() -> None:
    """Trace :class:`ExportedJit` functions as plain ``eqx.filter_jit`` ones again (the default)."""
    global _EXPORT_DIR
    _EXPORT_DIR = None


def _fingerprint() -> str:
    """The package's source, JAX's versions, the backend and its device kind, and XLA_FLAGS: any change
    gives new program keys (a CPU program with LAPACK calls must not be loaded on a GPU)."""
    import jax
    import jaxlib

    device = jax.devices()[0]
    h = hashlib.sha256(f"{jax.__version__} {jaxlib.__version__} {jax.default_backend()} {device.device_kind} "
                       f"{os.environ.get('XLA_FLAGS', '')}".encode())
    root = Path(__file__).resolve().parent
    for f in sorted(root.rglob("*.py")):
        h.update(f.relative_to(root).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()


_FINGERPRINT: list[str] = []


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def _export(traced, leaves):
    """``jax.export`` of a jitted function, allowing the custom calls it lowers to (e.g. LAPACK's).

    jax.export refuses custom-call targets without a cross-version compatibility guarantee; a
    program here is only ever loaded by the same jax and jaxlib (:func:`_fingerprint`), where every
    target it names is registered, so the check is lifted for exactly the targets the program uses.
    """
    import re

    import jax

    try:
        return jax.export.export(traced)(*leaves)
    except ValueError as err:
        if "custom call" not in str(err):
            raise
    targets = sorted(set(re.findall(r"stablehlo\.custom_call @([\w.$-]+)", traced.lower(*leaves).as_text())))
    checks = [jax.export.DisabledSafetyCheck.custom_call(t) for t in targets]
    return jax.export.export(traced, disabled_checks=checks)(*leaves)


class ExportedJit:
    """``eqx.filter_jit(fn)`` whose traced program is kept on disk while :func:`enable_exported_programs` is on.

    The key of a program is the function's name, the static (non-array) part of the arguments
    (its ``repr``), the arrays' tree structure, shapes, dtypes and weak types, and
    :func:`_fingerprint`. The output must be a pytree of arrays. A program that ``jax.export``
    refuses (a host callback, e.g. a lineax or equinox runtime check) runs the
    jit it was traced for (no second trace) and leaves a ``.refused`` marker, so later processes
    go straight to the plain jit; a corrupt file falls back to the plain jit too. A call under a
    transformation (any argument a tracer: ``grad``, ``vmap``, an outer ``jit``) is the plain jit's:
    an exported program is only run at host level, never differentiated or batched.
    """

    def __init__(self, fn):
        import equinox as eqx

        self.fn = fn
        self.jit = eqx.filter_jit(fn)
        self._programs: dict[str, tuple] = {}
        self._failed: set[str] = set()

    def __call__(self, *args):
        if _EXPORT_DIR is None:
            return self.jit(*args)
        import equinox as eqx
        import jax

        dyn, static = eqx.partition(args, eqx.is_array)
        leaves, tree = jax.tree.flatten(dyn)
        if any(isinstance(x, jax.core.Tracer) for x in leaves):
            return self.jit(*args)  # under a transformation (grad, vmap, jit): the jit composes, an export need not
        if not _FINGERPRINT:
            _FINGERPRINT.append(_fingerprint())
        spec = [(tuple(x.shape), str(x.dtype), bool(getattr(x, "weak_type", False))) for x in leaves]
        text = repr((self.fn.__module__, self.fn.__qualname__, static, tree, spec, _FINGERPRINT[0]))
        key = hashlib.sha256(text.encode()).hexdigest()[:32]
        if key in self._failed or (_EXPORT_DIR / f"{key}.refused").exists():
            return self.jit(*args)
        try:
            run, out_tree = self._program(key, _EXPORT_DIR, leaves, tree, static)
            out = run(*leaves)
        except Exception as err:  # noqa: BLE001 (a corrupt, unreadable or unrunnable program: the plain jit answers)
            _log.info("rimless_jax: %s not loaded (%s: %s)", self.fn.__qualname__, type(err).__name__, err)
            self._failed.add(key)
            return self.jit(*args)
        return jax.tree.unflatten(out_tree, out)

    def _program(self, key, folder: Path, leaves, tree, static):
        """(a callable of the leaves, the output tree): the exported program, or the traced jit."""
        import jax

        if key in self._programs:
            return self._programs[key]
        prog, skel = folder / f"{key}.jaxexport", folder / f"{key}.out.pkl"
        if prog.exists() and skel.exists():
            exp = jax.export.deserialize(bytearray(prog.read_bytes()))
            self._programs[key] = (exp.call, jax.tree.structure(pickle.loads(skel.read_bytes())))
            return self._programs[key]
        import equinox as eqx
        import numpy as np

        trees = []

        def flat(*lv):
            out_leaves, out_tree = jax.tree.flatten(self.fn(*eqx.combine(jax.tree.unflatten(tree, lv), static)))
            trees.append(out_tree)
            return out_leaves

        traced = jax.jit(flat)
        try:
            exp = _export(traced, leaves)
        except Exception as err:  # noqa: BLE001 (refused, e.g. host callbacks: run the traced jit instead)
            if not trees:  # the function itself failed to trace: let the plain jit raise its error
                raise
            _log.info("rimless_jax: %s not exported (%s: %s)", self.fn.__qualname__, type(err).__name__, err)
            _atomic_write(folder / f"{key}.refused", f"{type(err).__name__}: {err}".encode())
            self._programs[key] = (traced, trees[0])
            return self._programs[key]
        skeleton = jax.tree.unflatten(trees[0], [np.zeros(a.shape, a.dtype) for a in exp.out_avals])
        _atomic_write(skel, pickle.dumps(skeleton))
        _atomic_write(prog, bytes(exp.serialize()))
        self._programs[key] = (exp.call, trees[0])
        return self._programs[key]


__all__ = ["CLASSIC_CPU_EMITTERS", "HOST_DEVICES", "MAX_HOST_DEVICES", "UNOPTIMISED_CPU_CODE", "ExportedJit", "default_cache_dir", "disable_exported_programs",
           "enable_compilation_cache", "enable_exported_programs", "prefer_fast_cpu_compiles", "prefer_host_devices", "prefer_unoptimised_code",
           "unoptimised_code_in", "usable_cores"]
