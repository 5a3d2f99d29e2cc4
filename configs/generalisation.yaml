# Do drivers travel? Train on (a) the built-in town only, (b) Tampa from its one spawn, (c) Tampa and
# San Diego from 4 spawns each (8 episodes per genome and generation, fitness their mean); then drive
# each run's best driver on the town and both offline cities from 4 spawns each (`eval` below).
# `taichi-ads analyze` writes the train x test matrix (generalisation.png, generalisation.csv and a
# table of mean route progress with 95 % CIs over seeds) into the report.
#   taichi-ads scenario fetch pasadena   # not needed: Pasadena is left out, it needs a download
#   taichi-ads sweep configs/generalisation.yaml --out results/generalisation
# 3 configurations x 3 seeds = 9 runs of 40 cars for 40 generations.
name: generalisation
base:                   # configs/city.yaml's driver, shorter (an inline base starts from the code defaults)
  population: 40
  generations: 40
  selection: elitist
  elitist_fraction: 0.2
  elites: 2
  mutation: gaussian
  mutation_chance: 50
  mutation_rate: 20
  network: {hidden_layers: 1, neurons_per_layer: 8}
  navigator: {kind: route, lookahead_m: [10, 25, 50], offset_scale_m: 5}   # map-independent route inputs
  episode: {max_s: 60}
  record_best: false
runs:
  - name: town
    scenario: town
  - name: tampa
    scenario: tampa
  - name: tampa+san_diego-4spawns
    scenario: [tampa, san_diego]
    episode.spawns: 4
eval:
  scenarios: [town, tampa, san_diego]
  spawns: 4
replicates: 3
