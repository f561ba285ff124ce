#!/usr/bin/env bash
# Cold wall time of each command (no compilation cache: RIMLESS_JAX_NO_CACHE=1), one after another.
# Run from the repository root with the package installed: bash benchmarks/cli_cold_times.sh
export RIMLESS_JAX_NO_CACHE=1
for c in "cycle" "optimal-torso" "design --objective impact" \
         "continuation --param K --from -0.5 --to 1.5 --controller dt" "manipulator" "simulate" "roa --controller dt" \
         "metastability --sigma-deg 1" "metastability --sigma-deg 1 --controller dt"; do
  s=$(date +%s.%N)
  python -c "import sys; from rimless_jax.cli import main; sys.exit(main(sys.argv[1:]))" $c --json --quiet > /dev/null 2>&1
  rc=$?
  e=$(date +%s.%N)
  printf '%-62s %6.1f s  (exit %d)\n' "rimless-jax $c --json" "$(echo "$e - $s" | bc)" "$rc"
done
