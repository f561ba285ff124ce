"""Sharded, chunked evaluation of a per-sample function over a large batch.

``batch_apply(fn, xs, args=...)`` computes ``fn(x, *args)`` for every row ``x`` of ``xs``:
vmapped over the rows of fixed-size chunks (device memory bounded by one chunk, one compile),
each chunk sharded over a 1-D device mesh ``("batch",)``, ``args`` replicated, results copied
to host numpy chunk by chunk. The compiled function is cached per ``(fn, mesh)``: pass
module-level functions and put everything that varies into ``args`` as arrays.

Multi-host: after ``jax.distributed.initialize(...)`` on every process, ``jax.devices()`` lists
the devices of all processes and the default mesh spans them. Every process calls
``batch_apply`` with the *same* ``xs`` and ``args``; each places only the rows of its own
devices (:func:`_put`), XLA runs the chunk over all of them (the batched while loops'
predicates are all-reduced across processes: gloo on CPU, NCCL on GPU), and every process
gets the whole result (:func:`_fetch`). tests/test_multihost.py checks two CPU processes
against one process bit for bit.

Derivation: docs/derivations.md#batch-evaluation
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from typing import Any

import equinox as eqx
import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from rimless_jax.errors import RimlessError
from rimless_jax.model.types import SampleRows

__all__ = ["MIN_CHUNK", "ProgressBar", "as_rows", "batch_apply", "batch_mesh"]

AXIS = "batch"

MIN_CHUNK = 16
"""Fewest rows per device call (padded): batches of 1…16 rows, such as a study's boundary
refinements, run one compiled program instead of one per size (a 1-row and a 9-row call of a
study compiled twice before, 0.2–4 s each; 16 rows of an integrated map cost milliseconds)."""


def batch_mesh(devices: Sequence[jax.Device] | None = None) -> Mesh:
    """A 1-D device mesh for :func:`batch_apply`.

    Arguments:
        devices: the devices (default: every device of every process, ``jax.devices()``).

    Returns:
        ``Mesh(devices, ("batch",))``.
    """
    devs = list(devices) if devices is not None else jax.devices()
    return Mesh(np.array(devs), (AXIS,))


class ProgressBar:
    """The chunk progress bar of :func:`batch_apply`: tqdm on stderr (ETA, samples/s), drawn only
    when stderr is a terminal and only by process 0.

    Arguments:
        total: number of chunks.
        n_samples: number of samples over all chunks (for the rate).
        desc: a prefix.
        enabled: draw at all (False: never; True: when stderr is a terminal).
    """

    def __init__(self, total: int, n_samples: int, desc: str = "", enabled: bool = True):
        from tqdm.auto import tqdm

        self.total, self.per_chunk = total, n_samples / max(total, 1)
        self.bar = tqdm(total=n_samples, desc=desc.strip() or None, unit="sample", unit_scale=True,
                        disable=True if not (enabled and jax.process_index() == 0) else None, leave=False)
        self.enabled = not self.bar.disable

    def update(self, done: int) -> None:
        """Advance the bar to ``done`` chunks (and close it at ``total``).

        Arguments:
            done: chunks finished so far.
        """
        self.bar.update(round(done * self.per_chunk) - self.bar.n)
        if done >= self.total:
            self.bar.close()


@functools.lru_cache(maxsize=64)
def _compiled(fn: Callable, mesh: Mesh):
    """jit(vmap(fn)) with the batch sharded over the mesh axis and ``args`` replicated.

    GSPMD partitions the vmapped computation by the batch axis. (``jax.shard_map`` would
    avoid the all-reduce of the batched while-loop predicate, but diffrax's/lineax's loops
    do not trace under it in jax 0.10: carry types gain a varying-axis annotation.)
    """
    batch, repl = NamedSharding(mesh, P(AXIS)), NamedSharding(mesh, P())

    @eqx.filter_jit
    def run(xs, args):
        dyn, static = eqx.partition(args, eqx.is_array)
        dyn = jax.lax.with_sharding_constraint(dyn, repl)
        xs = jax.lax.with_sharding_constraint(xs, batch)
        a = eqx.combine(dyn, static)
        out = jax.vmap(lambda x: fn(x, *a))(xs)
        return jax.lax.with_sharding_constraint(out, batch)

    return run


def _put(mesh: Mesh, chunk: np.ndarray) -> jax.Array:
    """One chunk as a global array sharded over the batch axis.

    Every process holds the whole chunk on the host; each copies to its own (addressable)
    devices only the rows the sharding assigns them, by global index. That holds for any
    order of the mesh's devices (a process's rows need not be one contiguous block), and on
    one process it is a plain sharded ``device_put``.

    Arguments:
        mesh: the batch mesh (possibly spanning several processes).
        chunk: ``(C, ...)`` rows, C a multiple of the mesh size, the same on every process.

    Returns:
        The global ``jax.Array`` of shape ``chunk.shape``.
    """
    return jax.make_array_from_callback(chunk.shape, NamedSharding(mesh, P(AXIS)), lambda index: chunk[index])


def _fetch(out: Any) -> Any:
    """The chunk's outputs as host numpy arrays on every process.

    On one process a copy; on several, ``multihost_utils.process_allgather`` gathers the rows
    held by the other processes' devices (a collective: every process must call it).

    Arguments:
        out: the compiled function's output pytree (global arrays sharded over the batch axis).

    Returns:
        The same pytree of numpy arrays, whole on every process.
    """
    if jax.process_count() == 1:
        return jax.tree.map(np.asarray, out)
    from jax.experimental import multihost_utils

    return jax.tree.map(np.asarray, multihost_utils.process_allgather(out, tiled=True))


def batch_apply(
    fn: Callable,
    xs: SampleRows | jax.Array,
    args: tuple = (),
    *,
    chunk_size: int = 1 << 16,
    mesh: Mesh | None = None,
    progress: bool | None = None,
    desc: str = "",
    pad_to_chunk: bool = False,
) -> Any:
    """``fn(x, *args)`` for every row of ``xs``, vmapped, sharded over the devices and chunked.

    Results do not depend on ``chunk_size`` or on the number of devices beyond round-off (a
    program compiled for another per-device shape may round differently; tested), nor on how
    the mesh's devices are split over processes: under ``jax.distributed`` every process calls
    this with the same ``xs`` and ``args`` and gets the whole result (module docstring; bit for
    bit the one-process result on the same mesh size, tests/test_multihost.py).

    Arguments:
        fn: (row, *args) ↦ pytree of arrays; a module-level function (the compiled form is
            cached per function).
        xs: the rows, shape ``(N, ...)`` (converted to float64).
        args: pytrees replicated on every device; arrays in them do not recompile.
        chunk_size: rows per device call (rounded up to a multiple of the device count and
            capped at the padded batch size).
        mesh: the device mesh (default :func:`batch_mesh` over all devices).
        progress: draw a progress bar; None: when there are more than 4 chunks.
        desc: the bar's prefix.
        pad_to_chunk: run chunks of ``chunk_size`` rows (rounded up to the device count) even when
            N is smaller, so that calls with different N share one compiled program (a refinement
            loop, a sweep); the padding rows repeat the last row and are dropped. Without it a
            chunk still has at least :data:`MIN_CHUNK` rows (or ``chunk_size``, if smaller).

    Returns:
        ``fn``'s output pytree with a leading axis of length N, as host numpy arrays.

    Raises:
        RimlessError: ``xs`` has no row, or ``chunk_size`` < 1.
    """
    xs = np.asarray(xs, dtype=np.float64)
    if xs.ndim < 1 or xs.shape[0] == 0:
        raise RimlessError("batch_apply: xs must have at least one row")
    if int(chunk_size) < 1:
        raise RimlessError(f"batch_apply: chunk_size must be >= 1, got {chunk_size}")
    mesh = mesh if mesh is not None else batch_mesh()
    n_dev = mesh.devices.size
    n = xs.shape[0]
    chunk = int(chunk_size) if pad_to_chunk else min(int(chunk_size), max(n, MIN_CHUNK))
    chunk = n_dev * math.ceil(chunk / n_dev)  # global devices: a multiple of the process count
    n_chunks = math.ceil(n / chunk)
    pad = n_chunks * chunk - n
    if pad:
        xs = np.concatenate([xs, np.repeat(xs[-1:], pad, axis=0)])
    run = _compiled(fn, mesh)
    bar = ProgressBar(n_chunks, n, desc, enabled=progress if progress is not None else n_chunks > 4)
    outs = []
    for c in range(n_chunks):
        out = run(_put(mesh, xs[c * chunk : (c + 1) * chunk]), args)
        outs.append(_fetch(out))
        bar.update(c + 1)
    merged = jax.tree.map(lambda *a: np.concatenate(a, axis=0), *outs)
    return jax.tree.map(lambda a: a[:n], merged)


def as_rows(*columns: np.ndarray | float) -> SampleRows:
    """Stack broadcast columns into an ``(N, k)`` float64 array (handy for sample grids).

    Arguments:
        columns: k arrays (or floats) broadcast against each other.

    Returns:
        (N, k) numpy array, N the broadcast size, one flattened column per argument.
    """
    cols = np.broadcast_arrays(*[np.asarray(c, dtype=np.float64) for c in columns])
    return np.stack([c.reshape(-1) for c in cols], axis=1)

