"""pytest plugin: every XLA compile of the suite by name and test (jax_log_compiles), per worker.

    RIMLESS_JAX_CACHE_DIR=$(mktemp -d) PYTHONPATH=benchmarks CI=true python -m pytest -q -p compile_log
    python benchmarks/compile_log.py          # compile seconds and counts per jitted name

Each xdist worker writes benchmarks/out/compile_log_<worker>.json: [test id, log line] for every
"Compiling ..." and "Finished XLA compilation ..." line. The 2026-12-21 suite run of 760 s and its
785 s of summed XLA compile (benchmarks/README.md, "Tracing") come from it.
"""
import collections, json, logging, os, re

import jax
import pytest

_OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "out")
_cur = {"t": None}
_rows = []


class _Handler(logging.Handler):
    def emit(self, rec):
        m = rec.getMessage()
        if m.startswith("Finished XLA compilation") or m.startswith("Compiling"):
            _rows.append((_cur["t"], m[:300]))


def pytest_configure(config):
    jax.config.update("jax_log_compiles", True)
    h = _Handler(level=logging.DEBUG)
    for name in ("jax._src.dispatch", "jax._src.interpreters.pxla", "jax._src.pjit", "jax"):
        lg = logging.getLogger(name)
        lg.addHandler(h)
        lg.setLevel(logging.DEBUG)
        lg.propagate = False


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    _cur["t"] = item.nodeid
    yield
    _cur["t"] = None


def pytest_sessionfinish(session):
    os.makedirs(_OUT, exist_ok=True)
    wid = os.environ.get("PYTEST_XDIST_WORKER", "main")
    with open(os.path.join(_OUT, f"compile_log_{wid}.json"), "w") as f:
        json.dump(_rows, f)


if __name__ == "__main__":
    import glob

    per = collections.defaultdict(lambda: [0, 0.0])
    for fname in glob.glob(os.path.join(_OUT, "compile_log_gw*.json")) or glob.glob(os.path.join(_OUT, "compile_log_*.json")):
        for _, m in json.load(open(fname)):
            hit = re.match(r"Finished XLA compilation of (.*) in ([0-9.e-]+) sec", m)
            if hit:
                per[hit.group(1)][0] += 1
                per[hit.group(1)][1] += float(hit.group(2))
    print(f"{sum(v[1] for v in per.values()):8.1f} s  in {sum(v[0] for v in per.values())} compiles")
    for name, (n, secs) in sorted(per.items(), key=lambda kv: -kv[1][1])[:30]:
        print(f"{secs:8.1f} s {n:5d}  {name}")
