# The held-out test city of the any-city benchmark (issue 21): never train on it. 20 random routes of
# 500 m on greenville_downtown.osm, found in $TAICHI_ADS_OSM_DIR (the project's test extracts; not shipped).
name: greenville_test
kind: osm
source: greenville_downtown.osm
route: {random: {count: 20, length_m: 500, seed: 1}}
credits: "© OpenStreetMap contributors"
