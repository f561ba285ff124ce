"""The full-model ROA's slow starts (``analysis.full_roa``: θ̇0 ≥ SLOW_START, first step on the time engine)
with the CT clip's kinks located (``BATCH_CONFIG``) and not (``VALUES_BATCH_CONFIG``, the study's).

    python benchmarks/check_slow_start_kinks.py [--samples N]

Each configuration runs in a fresh process (its own compiles; 2 host devices, as ``roa --full`` on a
2-core machine; the CLI's classic CPU emitters):
the first step of every slow start among ``--samples`` draws from the CT loop's default box, cold
(compile included) and warm; then the two results are compared row by row (status, section state).
"""
import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time

CHILD = "--child"


def child(kinks: str, n: int, out: str) -> None:
    import numpy as np

    from rimless_jax.compilation_cache import prefer_fast_cpu_compiles

    prefer_fast_cpu_compiles()
    from rimless_jax.analysis import full_roa as fr
    from rimless_jax.analysis.batch import batch_apply
    from rimless_jax.analysis.empirical import BATCH_CONFIG, VALUES_BATCH_CONFIG
    from rimless_jax.model import WheelParams

    p = WheelParams()
    loop = fr.full_loop(p, math.radians(18.26), "ct")
    box = fr.default_box(loop.y_star, p)
    ys = np.random.default_rng(0).uniform(box[:, 0], box[:, 1], size=(n, 3))
    ys = ys[ys[:, 1] >= fr.SLOW_START]
    cfg = BATCH_CONFIG if kinks == "located" else VALUES_BATCH_CONFIG
    times = []
    for _ in range(2):
        t = time.perf_counter()
        y1, st = batch_apply(fr._first_step_row, ys, (loop.system, cfg), chunk_size=1 << 14)
        times.append(time.perf_counter() - t)
    np.savez(out, y=np.asarray(y1), s=np.asarray(st))
    print(json.dumps({"kinks": kinks, "rows": len(ys), "cold": times[0], "warm": times[1]}))


if __name__ == "__main__":
    if sys.argv[1:2] == [CHILD]:
        child(sys.argv[2], int(sys.argv[3]), sys.argv[4])
        raise SystemExit(0)
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=100_000)
    args = ap.parse_args()
    import numpy as np

    env = dict(os.environ, XLA_FLAGS=(os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2").strip())
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for kinks in ("located", "not located"):
            path = os.path.join(tmp, kinks.replace(" ", "_") + ".npz")
            res = subprocess.run([sys.executable, __file__, CHILD, kinks, str(args.samples), path], env=env,
                                 capture_output=True, text=True, check=True)
            r = json.loads(res.stdout.strip().splitlines()[-1])
            print(f"kinks {kinks}: {r['rows']} slow starts, cold {r['cold']:.1f} s, warm {r['warm']:.1f} s")
            out[kinks] = np.load(path)
        a, b = out["located"], out["not located"]
        walk = (a["s"] == 0) & (b["s"] == 0)
        print(f"status differs in {(a['s'] != b['s']).sum()} rows; max |dy| over {walk.sum()} walking rows: "
              f"{np.abs(a['y'] - b['y'])[walk].max():.2e}")
