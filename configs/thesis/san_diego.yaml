# The thesis's San Diego runs (its table 2): 20 cars, its behaviour
# (preset: thesis). mutation_chance and mutation_rate in percent; hidden_layers = the thesis's layers.
# replicates: 5 seeds per run (the thesis ran 1: --set replicates=1 reproduces that).
name: thesis-san-diego
base:
  preset: thesis
  scenario: san_diego
  population: 20
replicates: 5
runs:
  - {name: SDSim1, generations: 300, mutation_chance: 50, mutation_rate: 2, network.hidden_layers: 6, network.neurons_per_layer: 3, selection: tournament}
  - {name: SDSim2, generations: 300, mutation_chance: 70, mutation_rate: 4, network.hidden_layers: 2, network.neurons_per_layer: 4, selection: elitist}
  - {name: SDSim3, generations: 300, mutation_chance: 60, mutation_rate: 3, network.hidden_layers: 7, network.neurons_per_layer: 5, selection: roulette}
  - {name: SDSim4, generations: 300, mutation_chance: 70, mutation_rate: 4, network.hidden_layers: 1, network.neurons_per_layer: 1, selection: tournament_random}
  - {name: SDSim5, generations: 300, mutation_chance: 40, mutation_rate: 2, network.hidden_layers: 3, network.neurons_per_layer: 9, selection: tournament}
  - {name: SDSim6, generations: 300, mutation_chance: 30, mutation_rate: 4, network.hidden_layers: 10, network.neurons_per_layer: 6, selection: elitist}
  - {name: SDSim7, generations: 300, mutation_chance: 50, mutation_rate: 3, network.hidden_layers: 3, network.neurons_per_layer: 6, selection: elitist}
