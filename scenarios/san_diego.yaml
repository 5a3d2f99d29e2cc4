# taichi-ads scenario, kind "osm" (keys: see scenarios/tampa.yaml).
#
# University Town Center, San Diego, CA, with Interstate 5 and its interchange: a loop of about
# 2 km south on Genesee Avenue, west on Nobel Drive, north on Regents Road and east on La Jolla
# Village Drive. Get the data with `taichi-ads scenario fetch san_diego`.
name: san_diego
kind: osm
source: san_diego_utc.osm
bbox: [32.8548, -117.2361, 32.8764, -117.2052]
spawn: {lat: 32.8724177, lon: -117.2141305, heading_deg: -90}   # the route start, heading south
route:
  via:
    - [32.8724177, -117.2141305]   # Genesee Avenue at La Jolla Village Drive
    - [32.8668996, -117.2136811]   # Genesee Avenue at Nobel Drive
    - [32.8675154, -117.2191288]   # Regents Road at Nobel Drive
    - [32.8715654, -117.2183436]   # Regents Road at La Jolla Village Drive
    - [32.8724177, -117.2141305]
waypoint_spacing_m: 10
credits: "© OpenStreetMap contributors"
