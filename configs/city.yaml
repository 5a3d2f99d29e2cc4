# The recommended experiment for OSM cities: drivers that follow a whole city route through its
# junctions. Chosen by measurement (benchmarks/README.md, "Learning a city route"):
# - route inputs (navigator kind `route`): the bearings of the route 10, 25 and 50 m ahead and the
#   offset from it; without them no configuration learned to turn at a junction;
# - 4 spawns spread along the route: every genome meets every stretch of it (all junctions) from
#   generation 0, and its fitness is the mean over the 4 episodes;
# - an episode long enough for a lap (160 s: the Tampa and San Diego loops are about 2.1 km);
# - 60 cars, elitist selection from the best 20 %, 2 elites, gaussian mutation of rate 20 %: with 40
#   cars or rate 10 %, some seeds stayed behind one sharp corner for 200 generations;
# - a small network (1 hidden layer of 8): the bearings make steering nearly linear.
# Use:  taichi-ads run configs/city.yaml --set scenario=san_diego
scenario: tampa
seed: 1
population: 60
generations: 200
selection: elitist
elitist_fraction: 0.2   # parents come from the best 20 %
elites: 2               # the best 2 drive again unchanged
mutation: gaussian      # w += N(0, (rate/100)^2)
mutation_chance: 50     # percent per weight
mutation_rate: 20       # percent: larger steps than the town needs, to get past hard corners
network:
  hidden_layers: 1
  neurons_per_layer: 8
sensors:
  count: 5
  length_m: 25
normalize_inputs: true
navigator:
  kind: route
  lookahead_m: [10, 25, 50]
  offset_scale_m: 5
episode:
  max_s: 160
  spawns: 4
fitness: route
fitness_aggregate: mean
record:
  every: 10              # the best car of every 10th generation and the last: replay and --animate show them
