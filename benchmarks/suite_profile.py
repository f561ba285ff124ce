"""Where the test suite's time goes: a pytest plugin summing jax.monitoring's durations per test.

    RIMLESS_JAX_CACHE_DIR=$(mktemp -d) PYTHONPATH=benchmarks CI=true python -m pytest -q -p suite_profile
    python benchmarks/suite_profile.py          # prints the totals and the 30 slowest tests

Each xdist worker writes benchmarks/out/suite_profile_<worker>.json (trace, lowering and XLA
compile seconds: /jax/core/compile/*_duration). The 2026-12-20 numbers in benchmarks/README.md
("Compile time and XLA's CPU emitters") come from it.
"""
import collections, json, os, time
import jax.monitoring as mon
import pytest

_OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "out")

_tot = collections.defaultdict(float)
_cur = {"test": None}
_per = collections.defaultdict(lambda: collections.defaultdict(float))

def _listener(event, duration, **kw):
    _tot[event] += duration
    if _cur["test"]:
        _per[_cur["test"]][event] += duration

mon.register_event_duration_secs_listener(_listener)

@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    _cur["test"] = item.nodeid
    t = time.perf_counter()
    yield
    _per[item.nodeid]["wall"] += time.perf_counter() - t
    _cur["test"] = None

def pytest_sessionfinish(session):
    os.makedirs(_OUT, exist_ok=True)
    wid = os.environ.get("PYTEST_XDIST_WORKER", "main")
    with open(os.path.join(_OUT, f"suite_profile_{wid}.json"), "w") as f:
        json.dump({"total": _tot, "per": _per}, f)


if __name__ == "__main__":
    import glob

    tot, per = collections.defaultdict(float), {}
    for f in glob.glob(os.path.join(_OUT, "suite_profile_*.json")):
        d = json.load(open(f))
        for k, v in d["total"].items():
            tot[k] += v
        per.update(d["per"])
    for k, v in sorted(tot.items(), key=lambda kv: -kv[1])[:6]:
        print(f"{v:8.1f} s  {k}")
    print(f"{sum(p['wall'] for p in per.values()):8.1f} s  wall, summed over workers")
    c = "/jax/core/compile/"
    for n, p in sorted(per.items(), key=lambda kv: -kv[1]["wall"])[:30]:
        print(f"{p['wall']:6.1f}  trace {p.get(c + 'jaxpr_trace_duration', 0):5.1f}  lower "
              f"{p.get(c + 'jaxpr_to_mlir_module_duration', 0):5.1f}  compile {p.get(c + 'backend_compile_duration', 0):5.1f}  {n}")
