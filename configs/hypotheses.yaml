# A grid to test the thesis's three hypotheses on one city (Tampa), with the thesis's behaviour:
#   H1 network size (hidden layers x neurons) vs max fitness;
#   H2 mutation chance and rate vs mean population fitness and exploration (diversity);
#   H3 diversity by selection method.
# 2 x 2 network shapes x 2 chances x 2 rates x 4 selections = 64 configurations, 2 seeds each
# (128 runs, at least 32 per selection method and 64 per level of every other factor), 60
# generations of 20 cars. Sized for about 15 minutes on 2 cores (`--workers 2`).
name: hypotheses
base:
  preset: thesis
  scenario: tampa
  population: 20
  generations: 60
  record_best: false
grid:
  network.hidden_layers: [1, 3]
  network.neurons_per_layer: [3, 9]
  mutation_chance: [30, 70]
  mutation_rate: [2, 4]
  selection: [tournament, elitist, tournament_random, roulette]
replicates: 2
