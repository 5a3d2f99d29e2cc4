#!/usr/bin/env bash
# The figures of benchmarks/README.md's "Drivers that travel" and "Learning a city route" sections,
# in one go from a clone with its venv (.venv) and the OSM extracts (TAICHI_ADS_OSM_DIR or fetched):
#   bash benchmarks/cities.sh results/bench-cities      # about 30 minutes on 2 cores
set -euo pipefail
out="${1:-results/bench-cities}"
mkdir -p "$out"
ta=".venv/bin/taichi-ads"
py=".venv/bin/python"

echo "== episodes in one launch: car-steps/s of population x episodes cars against a plain population"
$ta bench --population 160 --steps 2000
$ta bench --population 20 --spawns 8 --steps 2000
$ta bench --scenario tampa --population 160 --steps 2000
$ta bench --scenario tampa --scenario san_diego --population 20 --spawns 4 --steps 2000

echo "== the city target: configs/city.yaml on Tampa and San Diego, seeds 1-3"
/usr/bin/time -f "%e s wall" $ta sweep configs/city_targets.yaml --out "$out/city-targets"
$py benchmarks/city_laps.py "$out/city-targets" --plot "$out/city-learning.png"

echo "== the ablation: inputs x spawns"
/usr/bin/time -f "%e s wall" $ta sweep configs/city_ablation.yaml --out "$out/city-ablation"
$py benchmarks/city_laps.py "$out/city-ablation"

echo "== generalisation: train x test"
/usr/bin/time -f "%e s wall" $ta sweep configs/generalisation.yaml --out "$out/generalisation"
sed -n '/## Generalisation/,$p' "$out/generalisation/analysis/report.md"
