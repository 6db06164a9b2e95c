#!/usr/bin/env bash
# Runs every benchmark pinned to one core, and the population statistics, then rewrites
# the README's figures between its <!-- figures:begin --> / <!-- figures:end --> markers.
#   scripts/bench.sh [--no-readme]
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
build=${EMBODY_BUILD:-$repo/build}
out=$build/bench-results
mkdir -p "$out"
pin=()
command -v taskset > /dev/null && pin=(taskset -c 0)
for exe in "$build"/bench/embody_*_bench; do
  name=$(basename "$exe")
  echo "== $name" >&2
  "${pin[@]}" "$exe" --benchmark_format=json --benchmark_out="$out/$name.json" \
    --benchmark_out_format=json --benchmark_repetitions=3 --benchmark_report_aggregates_only=true \
    > /dev/null
done
echo "== population (embody database --stats-json)" >&2
"${pin[@]}" "$build/apps/embody" database --subjects 100 --poses 38 --seed 1 --quiet --stats-json \
  --out "$out/population.embodydb" | tail -n 1 > "$out/population.json"
rm -f "$out/population.embodydb"
# The bilinear model: training the default model on the set-up's database (one core),
# and the evaluation of every variant on its held-out subjects (README's model table).
models=${EMBODY_CACHE:-$HOME/.cache/embody}/models
if [ -f "$models/default.embodydb" ]; then
  echo "== model (embody train, embody eval model --variants)" >&2
  start=$(date +%s.%N)
  "${pin[@]}" "$build/apps/embody" train --database "$models/default.embodydb" --hold-out 10 --quiet \
    --out "$out/default.embodymd" > "$out/train.txt"
  python3 -c "import json,sys; print(json.dumps({'train_seconds': $(date +%s.%N) - $start}))" > "$out/train.json"
  rm -f "$out/default.embodymd"
  "${pin[@]}" "$build/apps/embody" eval model --variants --json --quiet | tail -n 1 > "$out/model_eval.json"
else
  echo "== no default model database in $models: run scripts/setup.sh (model figures skipped)" >&2
fi
[ "${1:-}" = --no-readme ] || python3 "$repo/scripts/readme_figures.py" "$out" "$repo/README.md"
