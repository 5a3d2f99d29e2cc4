# taichi-ads scenario file, kind "roads" (the format is documented in scenarios/town.yaml).
#
# The built-in town's roads with a route that turns at its junctions both ways, so junction
# learning shows without city data: east on Main Street, left onto Church Street at the southern
# crossing, right onto School Lane at the T, left up Orchard Way (a T), left onto North Street (a T),
# then down Mill Road and back to Main Street. About 800 m: 3 left and 1 right junction turns, and
# through the four-way crossing of Church Street and Main Street.

name: town_junctions
kind: roads
description: "the town's roads; a loop that turns left and right at four junctions"
waypoint_spacing_m: 10
roads_from: town.yaml

route:
  points:
    - [40, 0]
    - [120, 0, 5]       # left: Main Street -> Church Street (the southern four-way crossing)
    - [120, 80, 5]      # right: Church Street -> School Lane (a T)
    - [220, 80, 5]      # left: School Lane -> Orchard Way (a T)
    - [220, 140, 30]    # Orchard Way's own bends
    - [180, 180, 30]
    - [180, 210, 5]     # left: Orchard Way -> North Street (a T)
    - [0, 210, 15]      # North Street -> Mill Road
    - [0, 140, 60]
    - [-15, 110, 60]
    - [-15, 80, 60]
    - [0, 50, 60]
    - [0, 0, 30]
    - [30, 0]           # back on Main Street; the loop closes to the start
  closed: true

spawn: auto
