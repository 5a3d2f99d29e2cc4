#!/usr/bin/env bash
# The CUDA backend measured on one machine, every figure printed with the device's name:
#   1. the tests marked gpu (pytest -m gpu; a skip counts as a failure here),
#   2. bench --arch cuda at 4,096, 65,536 and 262,144 cars,
#   3. the thesis's Tampa suite (configs/thesis/tampa.yaml) as one sweep on CUDA.
#
#     bash benchmarks/gpu.sh [OUT_DIR]     # default /tmp/gpu-bench
#
# Each stage has its own time limit (PYTEST_S, BENCH_S, SWEEP_S; defaults 150, 150, 180: under
# 8 minutes in all); a stage that fails or runs out of time is reported and the next one still runs.
# The sweep resumes where a stopped one left off (run the script again with the same OUT_DIR).
# Tampa needs its OSM extract: TAICHI_ADS_OSM_DIR (default ../shared/osm beside the repository);
# SWEEP_ARGS adds options to the sweep (e.g. "--workers 2"). PYTHON: the interpreter (default .venv's).
# Exit status: 0 when every stage passed, 1 when one or more failed, 2 when there is no CUDA device.
# Logs and the figures' files land in OUT_DIR: pytest.log, bench.json, bench.log, sweep.log, tampa/.
set -u
cd "$(dirname "$0")/.." || exit 2
REPO=$(pwd)
OUT=${1:-/tmp/gpu-bench}
PY=${PYTHON:-$([ -x "$REPO/.venv/bin/python" ] && echo "$REPO/.venv/bin/python" || echo python3)}
PYTEST_S=${PYTEST_S:-150}
BENCH_S=${BENCH_S:-150}
SWEEP_S=${SWEEP_S:-180}
export TAICHI_ADS_OSM_DIR=${TAICHI_ADS_OSM_DIR:-$REPO/../shared/osm}
export ENABLE_TAICHI_HEADER_PRINT=0 MPLBACKEND=Agg
mkdir -p "$OUT" || { echo "gpu.sh: cannot create $OUT"; exit 2; }
failed=()
figures=()

stage() {  # stage NAME LIMIT_S LOG COMMAND...: run with a time limit, report how it ended
  local name=$1 limit=$2 log=$3 t0 rc
  shift 3
  echo "== $name (limit ${limit} s, log $log)"
  t0=$(date +%s)
  timeout -k 10 "$limit" "$@" >"$log" 2>&1
  rc=$?
  if [ "$rc" -eq 0 ]; then
    echo "   ok in $(( $(date +%s) - t0 )) s"
  else
    [ "$rc" -eq 124 ] || [ "$rc" -eq 137 ] && echo "   STOPPED: over its ${limit} s" \
      || echo "   FAILED: exit $rc after $(( $(date +%s) - t0 )) s"
    tail -n 15 "$log" | sed 's/^/   | /'
    failed+=("$name")
  fi
  return "$rc"
}

# ---------------------------------------------------------------- 0. the device
echo "== device"
SMI=$(command -v nvidia-smi >/dev/null && timeout 20 nvidia-smi --query-gpu=name,memory.total,driver_version \
      --format=csv,noheader 2>/dev/null | head -n 1)
echo "   nvidia-smi: ${SMI:-not here}"
PROBE='import sys, taichi as ti
from taichi_ads import runtime
from taichi_ads.errors import ConfigError
try:
    runtime.init("cuda")
except ConfigError as exc:
    sys.exit(str(exc))
print(runtime.device_name(), "| Taichi", ".".join(map(str, ti.__version__)))'
TAICHI_DEVICE=$(timeout -k 5 120 "$PY" -c "$PROBE" 2>"$OUT/device.log")
if [ $? -ne 0 ] || [ -z "$TAICHI_DEVICE" ]; then
  echo "   Taichi: no CUDA device: $(tail -n 1 "$OUT/device.log")"
  echo "gpu.sh: there is no CUDA device for Taichi here; nothing to measure (exit 2)"
  exit 2
fi
echo "   Taichi: $TAICHI_DEVICE"
DEVICE=${SMI%%,*}
DEVICE=${DEVICE:-${TAICHI_DEVICE%% |*}}

# ---------------------------------------------------------------- 1. the gpu tests
if stage "tests marked gpu" "$PYTEST_S" "$OUT/pytest.log" \
    env TAICHI_ADS_REQUIRE_GPU=1 "$PY" -m pytest -m gpu -q -rs -p no:cacheprovider; then :; fi
figures+=("tests marked gpu: $(grep -E '(passed|failed|error)' "$OUT/pytest.log" | tail -n 1) [$DEVICE]")

# ---------------------------------------------------------------- 2. bench
if stage "bench --arch cuda" "$BENCH_S" "$OUT/bench.log" \
    sh -c "\"$PY\" -m taichi_ads bench --arch cuda --population 4096 65536 262144 --json > \"$OUT/bench.json\""; then
  "$PY" - "$OUT/bench.json" "$DEVICE" <<'EOF' | tee "$OUT/bench.txt"
import json, sys
from taichi_ads.run.bench import format_table
report = json.load(open(sys.argv[1]))
print(format_table(report))
for r in report["results"]:
    print(f"FIGURE bench {r['cars']} cars: {r['car_steps_per_s'] / 1e6:.1f} M car-steps/s "
          f"({r['steps']} steps in {r['seconds']:.3f} s) [{sys.argv[2]}]")
EOF
  while IFS= read -r line; do figures+=("${line#FIGURE }"); done < <(grep '^FIGURE' "$OUT/bench.txt")
fi

# ---------------------------------------------------------------- 3. the thesis suite, Tampa
if "$PY" -m taichi_ads scenario list 2>/dev/null | grep -Eq "^tampa .* present"; then
  t0=$(date +%s)
  stage "sweep configs/thesis/tampa.yaml --arch cuda" "$SWEEP_S" "$OUT/sweep.log" \
    "$PY" -m taichi_ads sweep configs/thesis/tampa.yaml --arch cuda --out "$OUT/tampa" ${SWEEP_ARGS:-}
  wall=$(( $(date +%s) - t0 ))
  line=$("$PY" - "$OUT/tampa" "$wall" "$DEVICE" <<'EOF'
import json, sys
from pathlib import Path
runs = sorted(Path(sys.argv[1]).glob("runs/*/summary.json"))
done = [json.loads(p.read_text()) for p in runs]
finished = sum(s["generations_done"] >= s["generations"] for s in done)
steps = sum(s["car_steps"] for s in done)
wall = float(sys.argv[2])
print(f"thesis Tampa suite: {finished} runs finished ({len(done)} with a summary), {steps / 1e6:.1f} M car-steps "
      f"in {wall:.0f} s of wall, {steps / max(wall, 1e-9) / 1e6:.2f} M car-steps/s end to end [{sys.argv[3]}]")
EOF
  )
  echo "   $line"
  figures+=("$line")
else
  echo "== sweep configs/thesis/tampa.yaml: tampa's map data is not here (TAICHI_ADS_OSM_DIR=$TAICHI_ADS_OSM_DIR)"
  failed+=("thesis Tampa suite (no map data)")
fi

# ---------------------------------------------------------------- the figures
echo "== figures on $DEVICE (Taichi: $TAICHI_DEVICE; nvidia-smi: ${SMI:-none})"
for f in "${figures[@]}"; do echo "   $f"; done
printf '%s\n' "device: $DEVICE" "taichi: $TAICHI_DEVICE" "nvidia-smi: ${SMI:-none}" "${figures[@]}" >"$OUT/figures.txt"
if [ "${#failed[@]}" -gt 0 ]; then
  echo "gpu.sh: ${#failed[@]} stage(s) failed: $(IFS=';'; echo "${failed[*]}"); logs in $OUT"
  exit 1
fi
echo "gpu.sh: every stage passed; figures in $OUT/figures.txt"
