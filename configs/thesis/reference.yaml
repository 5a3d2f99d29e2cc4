# The thesis's reported results, beside which `taichi-ads analyze` puts a thesis suite's own.
#
# Read from the thesis's Chapter 5 tables (shared/seed/thesis.txt): Table 1 (Pasadena, 20 cars over
# 500 generations), Table 2 (San Diego, 20 cars over 300 generations) and Table 3 (Tampa, 20 cars over
# 300 generations). Each run is one seed of the thesis's Unity tool; the tables print whole numbers
# (the colour scales above tables 1 and 3 run up to 179.23 and 269.23, presumably PSim1's and TSim2's
# maxima unrounded; the whole numbers are kept here).
# The run names are those of configs/thesis/{pasadena,san_diego,tampa}.yaml.
#
#   max_fitness     the table's "Maximum Fitness" [the thesis's waypoint score, unitless]
#   median_fitness  the table's "Median Fitness" [same unit]
#   scenario        the city (this project's scenario name)
#   table           where the numbers are printed
#
# The thesis does not say over which generations "maximum" and "median" are taken; the analysis
# reads them as this project's best max over all generations and the final generation's median.
runs:
  PSim1:  {scenario: pasadena,  table: "Table 1", max_fitness: 179, median_fitness: 33}
  PSim2:  {scenario: pasadena,  table: "Table 1", max_fitness: 23,  median_fitness: 14}
  PSim3:  {scenario: pasadena,  table: "Table 1", max_fitness: 17,  median_fitness: 5}
  PSim4:  {scenario: pasadena,  table: "Table 1", max_fitness: 66,  median_fitness: 10}
  PSim5:  {scenario: pasadena,  table: "Table 1", max_fitness: 67,  median_fitness: 8}
  SDSim1: {scenario: san_diego, table: "Table 2", max_fitness: 111, median_fitness: 28}
  SDSim2: {scenario: san_diego, table: "Table 2", max_fitness: 140, median_fitness: 29}
  SDSim3: {scenario: san_diego, table: "Table 2", max_fitness: 144, median_fitness: 29}
  SDSim4: {scenario: san_diego, table: "Table 2", max_fitness: 131, median_fitness: 5}
  SDSim5: {scenario: san_diego, table: "Table 2", max_fitness: 39,  median_fitness: 28}
  SDSim6: {scenario: san_diego, table: "Table 2", max_fitness: 143, median_fitness: 28}
  SDSim7: {scenario: san_diego, table: "Table 2", max_fitness: 142, median_fitness: 27}
  TSim1:  {scenario: tampa,     table: "Table 3", max_fitness: 114, median_fitness: 27}
  TSim2:  {scenario: tampa,     table: "Table 3", max_fitness: 269, median_fitness: 26}
  TSim3:  {scenario: tampa,     table: "Table 3", max_fitness: 187, median_fitness: 14}
  TSim4:  {scenario: tampa,     table: "Table 3", max_fitness: 50,  median_fitness: 28}
