"""A persistent XLA compilation cache, so a repeated command does not compile again.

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


__all__ = ["default_cache_dir", "enable_compilation_cache"]
