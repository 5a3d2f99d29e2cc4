# taichi-ads scenario, kind "osm": a real street network from an OpenStreetMap extract.
#
#   source: file name, looked up in this folder, then $TAICHI_ADS_OSM_DIR, then the user cache
#           ($TAICHI_ADS_CACHE, else $XDG_CACHE_HOME/taichi-ads, else ~/.cache/taichi-ads); or a path
#   bbox: [south, west, north, east]  optional crop [deg]
#   spawn: auto | {lat, lon, heading_deg}  auto: on a straight stretch of the route near the centre,
#          heading along it; heading_deg counter-clockwise from east (0 east, 90 north), as in every
#          scenario file
#   route: explore | {length_m: M} | {via: [[lat, lon], ...]}  explore: a drivable loop of about 1 km
#          (or M metres, 200-5000) near the centre, no U-turns; via points are joined by shortest
#          paths along the roads, the route a loop when the last via point equals the first
#   waypoint_spacing_m: 10
#   layer_height_m: 6      height of one level (bridge, layer tag, lifted motorway) [m]
#   highway_classes: [...] drivable OSM highway classes (default: motorway to service, the links)
#
# Tampa Heights, just north of downtown Tampa, FL: a loop of about 2 km through the street grid,
# south on North Tampa Street, east on East Columbus Drive, north on North Florida Avenue and west
# on East Emily Street: the way the one-way pair runs (Tampa Street southbound, Florida Avenue
# northbound). Get the data with `taichi-ads scenario fetch tampa`.
name: tampa
kind: osm
source: tampa_heights.osm
bbox: [27.9649, -82.4730, 27.9786, -82.4539]
spawn: {lat: 27.967355, lon: -82.460886, heading_deg: -90}   # the route start, heading south
route:
  via:
    - [27.967355, -82.460886]   # North Tampa Street at East Columbus Drive
    - [27.966890, -82.459448]   # North Florida Avenue at East Columbus Drive
    - [27.975207, -82.459425]   # North Florida Avenue at East Emily Street
    - [27.975210, -82.460911]   # North Tampa Street at East Emily Street
    - [27.967355, -82.460886]
waypoint_spacing_m: 10
credits: "© OpenStreetMap contributors"
