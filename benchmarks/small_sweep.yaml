# The batching benchmark's small sweep (benchmarks/batching.sh): 2 x 2 configurations x 3 seeds,
# 20 cars, 30 generations on the built-in town. Every run shares one network shape, so `--batch auto`
# simulates them together; `--batch off` runs them one at a time.
name: small-sweep
base:
  scenario: town
  population: 20
  generations: 30
  # the GA settings its timings were measured with (the code defaults before they became the default
  # experiment's), kept so the runs stay the same
  elitist_fraction: 0.5
  elites: 1
  mutation: multiplicative
  mutation_rate: 3
grid:
  selection: [tournament, elitist]
  mutation_chance: [30, 70]
seeds: [1, 2, 3]
