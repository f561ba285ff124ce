"""Controllers tuned by gradient for a wider region of attraction (issue 13, part 3, objective (a)).

``python experiments/tuning.py [--quick] [--out DIR]`` writes ``tuning.json`` and ``tuning.png``;
``run(out_dir, quick)`` returns the key numbers (``rimless-jax reproduce`` calls it).
"""

import argparse

from rimless_jax.experiments.tuning import run

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="results/tuning")
    a = ap.parse_args()
    r = run(a.out, a.quick)
    for key in ("dt", "ct"):
        d = r.get(key)
        if d:
            print(f"{key}: {d['parameter_names']} {d['parameters_before']} -> {d['parameters_after']}; exact y_hi "
                  f"{d['measure_before']:.6f} -> {d['measure_after']:.6f} rad/s ({d['verdict']})")
    print(f"DT roll-back bound {r['dt_bound']['y_hi']:.6f} rad/s; wrote {a.out}/tuning.{{json,png}} ({r['seconds']:.1f} s)")
