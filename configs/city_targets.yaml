# The city target: configs/city.yaml on Tampa and San Diego, seeds 1, 2 and 3 (6 runs); the best car
# must complete a full lap within 200 generations, each run under 3 minutes on 2 cores.
#   taichi-ads sweep configs/city_targets.yaml --out results/city-targets
#   python benchmarks/city_laps.py results/city-targets
name: city_targets
base: city.yaml
grid:
  scenario: [tampa, san_diego]
seeds: [1, 2, 3]
