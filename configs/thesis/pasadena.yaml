# The thesis's Pasadena runs (its table 1): 20 cars, its behaviour
# (preset: thesis). mutation_chance and mutation_rate in percent; hidden_layers = the thesis's layers.
# replicates: 5 seeds per run (the thesis ran 1: --set replicates=1 reproduces that).
name: thesis-pasadena
base:
  preset: thesis
  scenario: pasadena
  population: 20
replicates: 5
runs:
  - {name: PSim1, generations: 500, mutation_chance: 50, mutation_rate: 3, network.hidden_layers: 8, network.neurons_per_layer: 6, selection: tournament}
  - {name: PSim2, generations: 500, mutation_chance: 40, mutation_rate: 3, network.hidden_layers: 6, network.neurons_per_layer: 12, selection: elitist}
  - {name: PSim3, generations: 500, mutation_chance: 50, mutation_rate: 4, network.hidden_layers: 8, network.neurons_per_layer: 20, selection: tournament_random}
  - {name: PSim4, generations: 500, mutation_chance: 40, mutation_rate: 3, network.hidden_layers: 3, network.neurons_per_layer: 6, selection: elitist}
  - {name: PSim5, generations: 500, mutation_chance: 70, mutation_rate: 2, network.hidden_layers: 2, network.neurons_per_layer: 2, selection: roulette}
