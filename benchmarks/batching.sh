#!/usr/bin/env bash
# Batched runs against one run at a time (issue 12's CPU targets), on this machine:
#   1. the small sweep (benchmarks/small_sweep.yaml: 12 runs of 20 cars, 30 generations, town),
#      --batch auto and --batch off;
#   2. the 55 offline thesis runs (configs/thesis/{tampa,san_diego}.yaml, 5 replicates), batched;
#   3. the hypotheses grid (configs/hypotheses.yaml: 128 runs), batched.
#
#     bash benchmarks/batching.sh [OUT_DIR]        # default /tmp/taichi-ads-batching
#
# Each sweep starts from an empty folder, so each figure is a whole `taichi-ads sweep` command,
# start-up, compiles and its analysis included. WORKERS (default 2) sets the processes; STAGES
# (default "small thesis hypotheses") picks the parts. Needs TAICHI_ADS_OSM_DIR for Tampa and San Diego.
set -euo pipefail
OUT=${1:-/tmp/taichi-ads-batching}
WORKERS=${WORKERS:-2}
TA=${TA:-taichi-ads}
STAGES=${STAGES:-small thesis hypotheses}
rm -rf "$OUT"
mkdir -p "$OUT"
timed() {  # timed LABEL COMMAND...: run it, print its wall time
  local label=$1; shift
  local t0=$SECONDS
  "$@" > "$OUT/$label.log" 2>&1 || { echo "$label: FAILED (see $OUT/$label.log)"; return 1; }
  echo "$label: $((SECONDS - t0)) s"
}
for stage in $STAGES; do
  case $stage in
    small)
      timed small-batched "$TA" sweep benchmarks/small_sweep.yaml --workers "$WORKERS" --out "$OUT/small-batched"
      timed small-off "$TA" sweep benchmarks/small_sweep.yaml --workers "$WORKERS" --batch off --out "$OUT/small-off"
      ;;
    thesis)
      t0=$SECONDS
      timed thesis-tampa "$TA" sweep configs/thesis/tampa.yaml --workers "$WORKERS" --out "$OUT/thesis-tampa"
      timed thesis-san-diego "$TA" sweep configs/thesis/san_diego.yaml --workers "$WORKERS" --out "$OUT/thesis-san-diego"
      echo "thesis suites (55 runs): $((SECONDS - t0)) s"
      ;;
    hypotheses)
      timed hypotheses "$TA" sweep configs/hypotheses.yaml --workers "$WORKERS" --out "$OUT/hypotheses"
      ;;
  esac
done
