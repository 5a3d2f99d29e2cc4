# taichi-ads scenario file, kind "roads": a road network written by hand as centre-lines.
#
# Units are metres and degrees in a local frame: x east, y north, headings counter-clockwise from east.
#
#   name: str                 scenario name (default: the file name without .yaml)
#   kind: roads               the builder that reads this file (scenario/town.py)
#   credits: str              shown under drawings and in run records
#   description: str          optional, one line
#   waypoint_spacing_m: 10    route waypoint spacing [m] (1-200); stretched to divide the route evenly
#   roads:                    list of roads; each is buffered by width_m / 2 and all are unioned
#     - name: str             unique; the route refers to roads by name
#       width_m: 9            kerb to kerb [m] (2-50)
#       z_m: 0                road height [m], optional; all roads of one file share it
#       points:               the centre-line, at least 2 items, each one of
#         - [x, y]              a point
#         - [x, y, r]           a corner rounded by an r-metre arc tangent to both neighbours
#         - arc: {center: [x, y], radius_m: r, start_deg: a, end_deg: b}
#                               an arc, counter-clockwise when b > a, clockwise when b < a
#   route:                    the path whose progress is scored; it must follow road centre-lines
#     roads: [name, ...]      road centre-lines chained end to start (each reversed as needed), or
#     points: [...]           a polyline, same item forms as road points
#     closed: true            true: a loop (the last waypoint joins the first)
#   spawn: auto               auto: the route start, heading along the route; or {x, y, heading_deg}
#                             or a list of those
#
# Roads meet where their centre-lines cross (a crossing) or where one ends on another (a T);
# a road end that touches nothing is a dead end. Flat caps end every road.
#
# The town: a ring road of about 1 km (Main Street, Harbour Road, North Street, Mill Road) with
# corners of 15, 30, 40 and 60 m radius and a gentle 60 m S-bend. Church Street crosses the ring in
# the south (a four-way crossing) and ends on it in the north (a T); School Lane leaves Church Street
# (a T), crosses the ring in the east (a four-way) and ends beyond it; Station Road (a T on North
# Street, a 30 m arc) and Chapel Close (a T on Church Street) are cul-de-sacs, as is Church Street's
# south end: four dead ends. Orchard Way winds from School Lane to North Street (two more Ts). The route drives the ring counter-clockwise from Main Street, through
# both crossings and past the T-junctions of Church Street and Station Road.

name: town
kind: roads
credits: "taichi-ads built-in town, drawn by the taichi-ads authors (no map data)"
description: "a small town: ring road of about 1 km, two crossings, six T-junctions, four dead ends"
waypoint_spacing_m: 10

roads:
  - name: Main Street
    width_m: 9
    points: [[40, 0], [200, 0]]
  - name: Harbour Road
    width_m: 9
    points: [[200, 0], [330, 0, 60], [330, 110, 40], [270, 210, 30], [200, 210]]
  - name: North Street
    width_m: 9
    points: [[200, 210], [0, 210, 15], [0, 165]]
  - name: Mill Road
    width_m: 9
    points: [[0, 165], [0, 140, 60], [-15, 110, 60], [-15, 80, 60], [0, 50, 60], [0, 0, 30], [40, 0]]
  - name: Church Street
    width_m: 8
    points: [[120, -60], [120, 210]]
  - name: School Lane
    width_m: 8
    points: [[120, 80], [390, 80]]
  - name: Station Road
    width_m: 7
    points:
      - [60, 210]
      - [60, 230]
      - arc: {center: [90, 230], radius_m: 30, start_deg: 180, end_deg: 90}
      - [130, 260]
  - name: Chapel Close
    width_m: 7
    points: [[120, 140], [40, 140]]
  - name: Orchard Way
    width_m: 7
    points: [[220, 80], [220, 140, 30], [180, 180, 30], [180, 210]]

route:
  roads: [Main Street, Harbour Road, North Street, Mill Road]
  closed: true

spawn: auto
