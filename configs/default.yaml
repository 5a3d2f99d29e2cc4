# The default experiment: 100 cars learn to drive the built-in town's 1 km loop.
# These are the code defaults (taichi_ads/config.py) written out, and nothing else: `taichi-ads keys`
# (every key with its unit and range), `run` without a config, `bench` and a sweep's inline base all
# start from them (tests/test_config.py checks it). These settings were chosen because they learn reliably here: elitist
# selection from the best 20 % with gaussian mutation reaches the 40 s time limit (~770 m) within
# about 60 generations on seeds 0-2, where the thesis's tournament scheme (configs/thesis.yaml)
# improves far more slowly.
scenario: town
seed: 0
generations: 50
population: 100
selection: elitist
elitist_fraction: 0.2   # parents come from the best 20 %
elites: 2               # the best 2 drive again unchanged
mutation: gaussian      # w += N(0, (rate/100)^2): can flip a weight's sign
mutation_chance: 50     # percent per weight
mutation_rate: 10       # percent
network:
  hidden_layers: 3
  neurons_per_layer: 6
sensors:
  count: 5
  length_m: 25
normalize_inputs: true
fitness: route
episode:
  max_s: 40
