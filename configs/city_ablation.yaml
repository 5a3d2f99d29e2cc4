# What makes junctions learnable? configs/city.yaml on Tampa and San Diego with the thesis's inputs
# (navigator none), the first navigator (turns: the next 3 segments' turn angles) and the route
# inputs, each from 1 spawn and from 4 spawns along the route; seeds 1-3 (36 runs).
#   taichi-ads sweep configs/city_ablation.yaml --out results/city-ablation
# Per run: benchmarks/city_laps.py DIR prints when each run's best car first completed a lap.
name: city_ablation
base: city.yaml
grid:
  scenario: [tampa, san_diego]
  navigator.kind: [none, turns, route]
  episode.spawns: [1, 4]
seeds: [1, 2, 3]
