# A driver for any city (issue 21): trained on generated maps and the shipped cities' random routes,
# never on one route, then tested on cities it never saw (benchmarks/any_city.sh).
#
# - scenario: a pool of 40 generated maps (8 random routes of 300 m each, tiled into one world) and
#   the random routes of Tampa and San Diego (20 of 500 m each);
# - episode.route_sample: each generation drives 6 routes of each scenario, drawn from (seed,
#   generation), so a population cannot learn a route by heart;
# - the route inputs (bearings of the route 10, 25 and 50 m ahead, and the offset from it): the driver
#   is told where the route goes, it has to learn to drive there;
# - the speed limit: two inputs (the limit where the car is, and its speed over it), and the speed rule
#   `penalty`: each metre driven faster than the limit's pace costs 2 metres of fitness.
scenario:
  - {kind: procedural, seed: 1000, pool: 40}
  - tampa_routes
  - san_diego_routes
seed: 1
population: 60
generations: 800
selection: elitist
elitist_fraction: 0.2
elites: 2
mutation: gaussian
mutation_chance: 50
mutation_rate: 20
network:
  hidden_layers: 1
  neurons_per_layer: 8
sensors:
  count: 5
  length_m: 25
navigator:
  kind: route
  lookahead_m: [10, 25, 50]
  offset_scale_m: 5
  speed_limit: true
rules:
  speeding: penalty
episode:
  max_s: 80
  spawns: 1
  route_sample: 6
fitness: route
fitness_aggregate: mean
record:
  every: 25
