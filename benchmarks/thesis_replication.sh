#!/usr/bin/env bash
# The thesis replication behind docs/thesis-replication.md: the thesis's suites (configs/thesis/*.yaml,
# 5 seeds per configuration) as `preset: thesis` runs them and again with `thesis_quirks: true`, each
# suite analysed on its own, then pooled over the cities (the thesis's appendix 4 pools its 16 runs).
#
#     bash benchmarks/thesis_replication.sh [OUT_DIR]     # default results/thesis-replication
#
# Pasadena joins when its data is here (`taichi-ads scenario fetch pasadena` needs the internet);
# otherwise it is skipped, and the script says so. WORKERS (default 2) sets the sweep's processes.
# A stopped script resumes where it stopped: each sweep skips the runs it has finished.
set -euo pipefail
OUT=${1:-results/thesis-replication}
WORKERS=${WORKERS:-2}
TA=${TA:-taichi-ads}
suites=()
for city in pasadena san_diego tampa; do
  if "$TA" scenario list | grep -Eq "^${city} .* present"; then
    suites+=("$city")
  else
    echo "== ${city}: its map data is not here (taichi-ads scenario fetch ${city}); left out"
  fi
done
for city in "${suites[@]}"; do
  for quirks in false true; do
    dir="$OUT/${city}-quirks-${quirks}"
    echo "== ${city}, thesis_quirks: ${quirks} -> ${dir}"
    "$TA" sweep "configs/thesis/${city}.yaml" --set "base.thesis_quirks=${quirks}" --out "$dir" --workers "$WORKERS"
    "$TA" analyze "$dir"
  done
done
"$TA" analyze "$OUT"/*-quirks-false --out "$OUT/pooled"
"$TA" analyze "$OUT"/*-quirks-true --out "$OUT/pooled-quirks"
echo "== done: $OUT/*/report.md"
