# The thesis's tool (`preset: thesis`, every value pinned in PRESETS in taichi_ads/config.py): 20 cars,
# raw inputs, its waypoint fitness, multiplicative mutation, 5 rays of 25 m, a 3 x 6 network, its car
# (55 deg steering, 1,000 kg), its stall rule on fitness and one-way streets that freeze a wrong-way car.
# `taichi-ads run configs/thesis.yaml --dry-run` prints every resolved value.
preset: thesis
scenario: town
seed: 0
generations: 300
selection: elitist       # the tool's default selection: parents from the top 50 %
elitist_fraction: 0.5
# thesis_quirks: true    # also reproduce the tool's known defects (roulette, tournament_random resets, MC + 1)
