# The thesis's Tampa runs (its table 3): 20 cars, its behaviour
# (preset: thesis). mutation_chance and mutation_rate in percent; hidden_layers = the thesis's layers.
# replicates: 5 seeds per run (the thesis ran 1: --set replicates=1 reproduces that).
name: thesis-tampa
base:
  preset: thesis
  scenario: tampa
  population: 20
replicates: 5
runs:
  - {name: TSim1, generations: 300, mutation_chance: 50, mutation_rate: 3, network.hidden_layers: 3, network.neurons_per_layer: 6, selection: elitist}
  - {name: TSim2, generations: 300, mutation_chance: 60, mutation_rate: 2, network.hidden_layers: 2, network.neurons_per_layer: 3, selection: tournament}
  - {name: TSim3, generations: 300, mutation_chance: 50, mutation_rate: 4, network.hidden_layers: 4, network.neurons_per_layer: 12, selection: tournament_random}
  - {name: TSim4, generations: 300, mutation_chance: 60, mutation_rate: 4, network.hidden_layers: 6, network.neurons_per_layer: 8, selection: roulette}
