"""This checkout against another commit, in one process: the reduced map batched and one call.

    python benchmarks/bench_ab.py REV [--n 20000] [--rounds 8]

This VM's speed drifts by ±25–100 % from minute to minute, so two commits timed in separate
processes compare the machine as much as the code. Here the other commit's package is exported
(``git archive REV rimless_jax``) into a temporary directory under another name
(``rimless_jax_ab``, its absolute imports rewritten), both are imported into one process, and
their programs run alternately, round after round: the ratio of the two is what to read. Rows:
the jitted vmapped reduced Poincaré map (θ engine, φ = 18.26°) returning y alone and returning
(y, StepResult), µs per sample; one unbatched call returning y, µs (median of 300, per round).
Both packages run under this process's JAX settings (this checkout's import sets them).
"""

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def export(rev: str, into: str) -> None:
    """``rev``'s rimless_jax as the package ``rimless_jax_ab`` under ``into``."""
    tar = subprocess.run(["git", "-C", REPO, "archive", rev, "rimless_jax"], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", into], input=tar, check=True)
    os.rename(os.path.join(into, "rimless_jax"), os.path.join(into, "rimless_jax_ab"))
    for root, _, files in os.walk(os.path.join(into, "rimless_jax_ab")):
        for f in files:
            if f.endswith(".py"):
                p = os.path.join(root, f)
                src = open(p, encoding="utf-8").read()
                open(p, "w", encoding="utf-8").write(re.sub(r"\brimless_jax\b", "rimless_jax_ab", src))


def programs(pkg: str):
    import importlib

    import jax

    importlib.import_module(pkg)
    model = importlib.import_module(pkg + ".model")
    sim = importlib.import_module(pkg + ".simulate")
    poincare = importlib.import_module(pkg + ".poincare")
    system = sim.reduced_system(model.paper.PHI0, model.WheelParams())
    cfg = sim.SolverConfig(engine="theta")
    whole = lambda y: poincare.poincare_map(system, y, cfg)
    only_y = lambda y: whole(y)[0]
    return jax.jit(jax.vmap(only_y)), jax.jit(jax.vmap(whole)), jax.jit(only_y)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev", help="the other commit (e.g. HEAD~1)")
    ap.add_argument("--n", type=int, default=20000, help="batch size")
    ap.add_argument("--rounds", type=int, default=8)
    args = ap.parse_args(argv)
    tmp = tempfile.mkdtemp()
    export(args.rev, tmp)
    sys.path.insert(0, tmp)
    sys.path.insert(0, REPO)
    import numpy as np

    import rimless_jax.model.params  # noqa: F401  (this checkout first: it applies rimless_jax.runtime's JAX settings)
    import jax
    import jax.numpy as jnp

    names = {"this checkout": "rimless_jax", args.rev: "rimless_jax_ab"}
    fs = {label: programs(pkg) for label, pkg in names.items()}
    ys = jnp.asarray(-np.random.default_rng(0).uniform(0.8, 3.0, args.n))
    y1 = jnp.asarray(-1.07)
    for f_y, f_all, g in fs.values():
        jax.block_until_ready((f_y(ys), f_all(ys), g(y1)))
    (a, _, _), (b, _, _) = fs.values()
    diff = float(jnp.max(jnp.abs(a(ys) - b(ys))))
    times = {label: ([], [], []) for label in fs}
    for _ in range(args.rounds):
        for label, (f_y, f_all, g) in fs.items():
            for k, f in enumerate((f_y, f_all)):
                t = time.perf_counter()
                jax.block_until_ready(f(ys))
                times[label][k].append((time.perf_counter() - t) / args.n * 1e6)
            one = []
            for _ in range(300):
                t = time.perf_counter()
                jax.block_until_ready(g(y1))
                one.append(time.perf_counter() - t)
            times[label][2].append(float(np.median(one)) * 1e6)
    print(f"async dispatch {jax.config.read('jax_cpu_enable_async_dispatch')}, batch {args.n}, {args.rounds} rounds (min / median)")
    for label, (t_y, t_all, t_one) in times.items():
        print(f"{label:>16s}: batched y {min(t_y):.3f} / {np.median(t_y):.3f} us/sample, (y, StepResult) "
              f"{min(t_all):.3f} / {np.median(t_all):.3f}, one call {min(t_one):.1f} / {np.median(t_one):.1f} us")
    (ty, ta, to), (uy, ua, uo) = times.values()
    print(f"ratio {args.rev} / this checkout: batched y {np.median(uy) / np.median(ty):.2f}, (y, StepResult) "
          f"{np.median(ua) / np.median(ta):.2f}, one call {np.median(uo) / np.median(to):.2f}; max |y difference| {diff:.1e}")


if __name__ == "__main__":
    main()
