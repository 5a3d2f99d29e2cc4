# taichi-ads scenario, kind "osm": Tampa Heights (the `tampa` extract) with 20 random routes of 500 m
# instead of one loop, each checked drivable and starting at its own start (see README, "Drivers for
# any city"). Training data for configs/any_city.yaml. Get the data with `taichi-ads scenario fetch tampa`.
name: tampa_routes
kind: osm
source: tampa_heights.osm
bbox: [27.9649, -82.4730, 27.9786, -82.4539]
route: {random: {count: 20, length_m: 500, seed: 1}}
waypoint_spacing_m: 10
credits: "© OpenStreetMap contributors"
