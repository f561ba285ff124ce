"""Where one CLI command's time goes: import, run, and jax.monitoring's trace/lower/compile/cache totals.

    python benchmarks/cli_profile.py simulate --json          # any rimless-jax argument list

Run it twice: the second run shows a warm command (the persistent cache and the exported programs
of ``compilation_cache``); a program that still compiles on the second run never reached the cache
(e.g. it holds a host callback: ``JAX_LOG_COMPILES=1`` names it).
"""
import collections
import contextlib
import io
import sys
import time

t0 = time.perf_counter()
import jax.monitoring as mon  # noqa: E402

totals, counts = collections.defaultdict(float), collections.Counter()


def _listen(event, duration, **kw):
    totals[event] += duration
    counts[event] += 1


mon.register_event_duration_secs_listener(_listen)
from rimless_jax.cli import main  # noqa: E402

t1 = time.perf_counter()
with contextlib.redirect_stdout(io.StringIO()):
    rc = main(sys.argv[1:])
t2 = time.perf_counter()
print(f"import {t1 - t0:.2f} s, run {t2 - t1:.2f} s, exit status {rc}")
for k, v in sorted(totals.items(), key=lambda kv: -kv[1])[:8]:
    print(f"{v:7.2f} s  {counts[k]:4d} events  {k}")
