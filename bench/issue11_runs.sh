#!/usr/bin/env bash
# Issue 11 measurement: Simulation 1 and 2, seeds 1-20, in-process, 2 at a time, niced.
#   bench/issue11_runs.sh CHECKOUT OUT_ROOT     then   python bench/issue11_table.py OUT_ROOT
set -u
src=$(cd "$1" && pwd); out=$2; mkdir -p "$out"; out=$(cd "$out" && pwd)
py=${PYTHON:-/work/main/.venv/bin/python}
for sc in sim1 sim2; do for s in $(seq 1 20); do echo "$sc $s"; done; done |
  xargs -P 2 -n 2 sh -c '
    d="$1/$3-$4"; [ -f "$d/summary.json" ] && exit 0; rm -rf "$d"
    cd "$0" && PYTHONPATH="$0" nice -n 10 "$2" -m world.cli run "$3" --seed "$4" --inprocess \
      --no-report --quiet --out "$d" > "$d.log" 2>&1' "$src" "$out" "$py"
