"""Multi-host batching for real: two ``jax.distributed`` CPU processes run ``batch_apply``.

Two local processes (one CPU device each, cross-process collectives by gloo, JAX's default on
CPU) form one two-device mesh; their results must equal, bit for bit, one process that has the
same two devices (``--xla_force_host_platform_device_count=2``). The function has a
data-dependent ``while_loop``, so the vmapped loop's predicate is all-reduced across the two
processes on every iteration; the reversed mesh checks that each process places its rows by
their global index.
"""

import os
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

CHILD = textwrap.dedent("""
    import sys
    import rimless_jax  # float64, before jax is imported
    import jax
    port, n_proc, proc, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    if n_proc > 1:
        jax.distributed.initialize(coordinator_address=f"127.0.0.1:{port}", num_processes=n_proc,
                                   process_id=proc, initialization_timeout=200)
    import jax.numpy as jnp
    import numpy as np
    from rimless_jax.analysis.batch import batch_apply, batch_mesh

    assert (jax.process_count(), len(jax.devices()), len(jax.local_devices())) == (n_proc, 2, 2 // n_proc)

    def relax(x, w):  # x ← w cos x + (1 − w) x from x0 = x[0] x[1] until |x − cos x| ≤ 1e-14
        def body(c):
            return w * jnp.cos(c[0]) + (1 - w) * c[0], c[1] + 1
        y, k = jax.lax.while_loop(lambda c: jnp.abs(c[0] - jnp.cos(c[0])) > 1e-14, body,
                                  (x[0] * x[1], jnp.int32(0)))
        return {"y": y, "iterations": k, "sin": w * jnp.sin(x)}

    xs = np.stack([np.linspace(-3.0, 3.0, 37), np.linspace(0.5, 2.0, 37)], 1)  # 4 chunks, last padded
    res = {}
    for name, devices in (("mesh", jax.devices()), ("reversed", jax.devices()[::-1])):
        o = batch_apply(relax, xs, (jnp.asarray(0.7),), chunk_size=10, mesh=batch_mesh(devices))
        res.update({f"{name}_{k}": v for k, v in o.items()})
    np.savez(out, **res)
""")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(port: int, n_proc: int, proc: int, out: Path) -> subprocess.Popen:
    env = dict(os.environ, JAX_PLATFORMS="cpu", JAX_CPU_COLLECTIVES_IMPLEMENTATION="gloo",
               XLA_FLAGS=os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={2 // n_proc}")
    return subprocess.Popen([sys.executable, "-c", CHILD, str(port), str(n_proc), str(proc), str(out)],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _wait_all(procs: list[subprocess.Popen], timeout: float = 300.0) -> None:
    """Wait for every process; if one fails or hangs, stop the others and show its output."""
    try:
        for p in procs:
            out, _ = p.communicate(timeout=timeout)
            assert p.returncode == 0, f"child {p.args[3:5]} exited {p.returncode}:\n{out[-4000:]}"
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.communicate()


def test_two_processes_equal_one_process_bit_for_bit(tmp_path):
    port = _free_port()
    one = tmp_path / "one.npz"
    procs = [_start(0, 1, 0, one)] + [_start(port, 2, i, tmp_path / f"proc{i}.npz") for i in range(2)]
    _wait_all(procs)
    ref = np.load(one)
    assert ref["mesh_iterations"].min() < ref["mesh_iterations"].max()  # rows really stop at different steps
    for i in range(2):  # every process holds the whole result
        got = np.load(tmp_path / f"proc{i}.npz")
        assert sorted(got) == sorted(ref)
        for key in ref:
            assert got[key].dtype == ref[key].dtype and got[key].shape == ref[key].shape
            np.testing.assert_array_equal(got[key], ref[key], err_msg=f"process {i}, {key}")
    for key in ("y", "iterations", "sin"):  # device order does not move rows
        np.testing.assert_array_equal(ref[f"reversed_{key}"], ref[f"mesh_{key}"])
