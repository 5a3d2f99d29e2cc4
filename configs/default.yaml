# The default experiment: 100 cars learn to drive the built-in town.
# Every key is optional; `taichi-ads run --help-config` lists them all with units and ranges.
scenario: town
seed: 0
generations: 50
population: 100
selection: tournament
mutation: multiplicative
mutation_chance: 50     # percent per weight
mutation_rate: 3        # percent
network:
  hidden_layers: 3
  neurons_per_layer: 6
sensors:
  count: 5
  length_m: 25
normalize_inputs: true
fitness: route
