#!/usr/bin/env bash
# Issue 11 measurement: Simulation 1 and 2, seeds 1-20, in-process, 2 at a time, niced.
#   [JOBS=2] bench/issue11_runs.sh CHECKOUT OUT_ROOT     then   python bench/issue11_table.py OUT_ROOT
set -u
src=$(cd "$1" && pwd); out=$2; mkdir -p "$out"; out=$(cd "$out" && pwd)
py=${PYTHON:-/work/main/.venv/bin/python}
# ORDER (optional): the "scenario seed" pairs, one per line; default: seeds 1-20 of sim1 and sim2, interleaved
order=${ORDER:-$(for s in $(seq 1 20); do echo "sim1 $s"; echo "sim2 $s"; done)}
echo "$order" |
  xargs -P "${JOBS:-2}" -n 2 sh -c '
    d="$1/$3-$4"; [ -f "$d/summary.json" ] && exit 0
    mkdir "$d.lock" 2>/dev/null || exit 0; rm -rf "$d"  # another worker has it
    cli=world.cli; [ -d "$0/world/runtime" ] && cli=world.runtime.cli
    cd "$0" && PYTHONPATH="$0" nice -n 10 "$2" -m $cli run "$3" --seed "$4" --inprocess \
      --no-report --quiet --out "$d" > "$d.log" 2>&1; rmdir "$d.lock"' "$src" "$out" "$py"
