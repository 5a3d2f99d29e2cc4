# taichi-ads scenario, kind "osm" (keys: see scenarios/tampa.yaml).
#
# Old Pasadena, CA, around Colorado Boulevard and Fair Oaks Avenue. No extract ships with the
# tests: get the data with `taichi-ads scenario fetch pasadena` (downloads this bbox from the
# Overpass API into the user cache). The loop runs east on Colorado Boulevard, south on Raymond
# Avenue, west on Green Street and north on Fair Oaks Avenue (about 1.2 km); via points snap to the
# nearest road within 50 m.
name: pasadena
kind: osm
source: pasadena.osm
bbox: [34.140, -118.158, 34.152, -118.140]
spawn: {lat: 34.14590, lon: -118.15020, heading_deg: 0}   # the route start, heading east
route:
  via:
    - [34.14590, -118.15020]   # Fair Oaks Avenue at Colorado Boulevard
    - [34.14590, -118.14860]   # Raymond Avenue at Colorado Boulevard
    - [34.14420, -118.14860]   # Raymond Avenue at Green Street
    - [34.14420, -118.15020]   # Fair Oaks Avenue at Green Street
    - [34.14590, -118.15020]
waypoint_spacing_m: 10
credits: "© OpenStreetMap contributors"
