# The any-city benchmark (issue 21): configs/any_city.yaml's driver trained on 1, 10, 100 and 1000
# generated maps, and on 40 generated maps plus the shipped cities' random routes, seeds 1-5; then
# `python benchmarks/any_city.py results/any_city_sweep-*/runs/*` tests every run's best driver on
# Austin and Greenville (never trained on) and writes the table and figure (benchmarks/README.md).
# 25 runs of 800 generations: hours on 2 cores. The 1000-map pool builds its maps once (about 20
# minutes, then cached). benchmarks/README.md has a shortened version (150 generations, seeds 1-2).
name: any_city_sweep
base: any_city.yaml
runs:
  - name: maps-1
    scenario: [{kind: procedural, seed: 1000}]
  - name: maps-10
    scenario: [{kind: procedural, seed: 1000, pool: 10}]
  - name: maps-100
    scenario: [{kind: procedural, seed: 1000, pool: 100}]
  - name: maps-1000
    scenario: [{kind: procedural, seed: 1000, pool: 1000}]
  - name: maps-40+cities
    scenario: [{kind: procedural, seed: 1000, pool: 40}, tampa_routes, san_diego_routes]
seeds: [1, 2, 3, 4, 5]
