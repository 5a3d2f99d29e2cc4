# taichi-ads scenario, kind "osm": University Town Center, San Diego (the `san_diego` extract) with 20
# random routes of 500 m, each checked drivable and starting at its own start. Training data for
# configs/any_city.yaml. Get the data with `taichi-ads scenario fetch san_diego`.
name: san_diego_routes
kind: osm
source: san_diego_utc.osm
bbox: [32.8548, -117.2361, 32.8764, -117.2052]
route: {random: {count: 20, length_m: 500, seed: 1}}
waypoint_spacing_m: 10
credits: "© OpenStreetMap contributors"
