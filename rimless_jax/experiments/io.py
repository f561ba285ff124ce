"""Atomic result files: a reader never sees a half-written JSON or PNG.

Each file is written to a temporary sibling and moved into place with ``os.replace``,
which is atomic on POSIX and Windows file systems, so an interrupted run leaves either
the old file or the new one. :func:`ensure_writable_dir` and :func:`check_figure_path` check
an output path before the work that fills it (a run must not compute for minutes and then
fail to save).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

from rimless_jax.errors import RimlessError
from rimless_jax.results import dumps


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; results are ordinary files
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def write_json(path: str | os.PathLike, obj: Any) -> Path:
    """Write ``obj`` as strict JSON (NaN → null), atomically."""
    text = dumps(obj, indent=1)
    return atomic_write_bytes(path, text.encode())


def save_figure(fig, path: str | os.PathLike, dpi: int = 150, bbox_inches: str | None = None) -> Path:
    """Save a matplotlib figure (format from the suffix), atomically, and close it.

    ``bbox_inches="tight"`` grows or crops the canvas to every artist, so a legend placed outside
    the axes is kept (``None``: the figure's own size)."""
    import io

    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format=Path(path).suffix.lstrip(".") or "png", dpi=dpi, bbox_inches=bbox_inches)
    plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())


def _probe(directory: Path) -> None:
    """Create and remove a file in ``directory`` (the one sure test: permissions, read-only
    file systems and ACLs all answer it); raises OSError."""
    with tempfile.TemporaryFile(dir=directory, prefix=".rimless-write-test-"):
        pass


def ensure_writable_dir(path: str | os.PathLike, what: str = "output directory") -> Path:
    """Create the directory ``path`` (and its parents) if needed and check a file can be written in it.

    Arguments:
        path: the directory.
        what: how messages name it (e.g. ``"--out"``).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        RimlessError: naming the path, when it is empty, is a file, lies under a file, or
            cannot be created or written.
    """
    if not str(path):
        raise RimlessError(f"{what}: give a directory, not an empty path")
    d = Path(path)
    if d.exists() and not d.is_dir():
        raise RimlessError(f"{what} {str(d)!r} is a file, not a directory")
    try:
        d.mkdir(parents=True, exist_ok=True)
        _probe(d)
    except OSError as e:
        raise RimlessError(f"{what} {str(d)!r}: cannot write there ({e.strerror or e})") from None
    return d


def check_figure_path(path: str | os.PathLike, what: str = "figure") -> Path:
    """Check that a figure can be saved at ``path``, before the work that draws it.

    Arguments:
        path: the file; its suffix (none: PNG) must be a format matplotlib writes.
        what: how messages name it (e.g. ``"--plot"``).

    Returns:
        ``path`` as a :class:`~pathlib.Path` (nothing is created).

    Raises:
        RimlessError: naming the path, when it is empty or a directory, its folder does not
            exist or cannot be written, the file exists read-only, or the format is unknown.
    """
    if not str(path):
        raise RimlessError(f"{what}: give a file name, not an empty path")
    f = Path(path)
    if f.is_dir():
        raise RimlessError(f"{what} {str(f)!r} is a directory, not a file")
    parent = f.parent
    if not parent.is_dir():
        raise RimlessError(f"{what} {str(f)!r}: the folder {str(parent)!r} does not exist")
    try:
        _probe(parent)
    except OSError as e:
        raise RimlessError(f"{what} {str(f)!r}: cannot write there ({e.strerror or e})") from None
    if f.exists() and not os.access(f, os.W_OK):
        raise RimlessError(f"{what} {str(f)!r}: the file exists and is read-only")
    from matplotlib.backend_bases import FigureCanvasBase

    fmt = f.suffix.lstrip(".").lower() or "png"
    if fmt not in FigureCanvasBase.get_supported_filetypes():
        known = ", ".join(sorted(FigureCanvasBase.get_supported_filetypes()))
        raise RimlessError(f"{what} {str(f)!r}: unknown figure format {fmt!r}; use one of {known}")
    return f
