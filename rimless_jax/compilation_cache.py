"""A persistent XLA compilation cache, so a repeated command does not compile again; faster CPU compiles.

Compiling the jitted maps and Newton solves is most of a cold command's time on a small CPU
machine; JAX can keep the compiled executables on disk. The CLI and ``reproduce`` switch it on.

Location: ``$RIMLESS_JAX_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/rimless_jax/xla`` (``~/.cache``
when XDG_CACHE_HOME is unset). Opt out with ``RIMLESS_JAX_NO_CACHE=1``.
"""

from __future__ import annotations

import logging
import os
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
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_use_fusion_emitters" in flags:
        return False
    os.environ["XLA_FLAGS"] = f"{flags} {CLASSIC_CPU_EMITTERS}".strip()
    return True


__all__ = ["CLASSIC_CPU_EMITTERS", "default_cache_dir", "enable_compilation_cache", "prefer_fast_cpu_compiles"]
