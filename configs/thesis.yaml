# The thesis's tool: raw inputs, its waypoint fitness, multiplicative mutation,
# 5 rays of 25 m, a 3 x 6 network and 20 cars (see PRESETS in taichi_ads/config.py).
preset: thesis
scenario: town
seed: 0
generations: 300
