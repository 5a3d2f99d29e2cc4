"""Speed limits: OSM `maxspeed`, else a default by road class, and the limit along each route.

The limit of a way is its `maxspeed` tag ("30 mph", "50", "50 km/h", "walk", "RU:urban"), else the
default of its `highway` class below (US urban practice, rounded to km/h). A route's limit per
segment is that of the way under the segment's middle at the route's height, so a route on a bridge
takes the bridge's limit, not that of the street below. NumPy and shapely; no Taichi.
"""

from __future__ import annotations

import re

import numpy as np
import shapely

from .core import DEFAULT_LIMIT_MPS

KMH = 1.0 / 3.6  # m/s per km/h
MPH = 0.44704  # m/s per mph
KNOT = 0.514444  # m/s per knot

# km/h by highway class where a way has no readable `maxspeed` (65 mph motorways, 25 mph streets).
CLASS_LIMIT_KMH: dict[str, float] = {
    "motorway": 105.0,
    "motorway_link": 65.0,
    "trunk": 90.0,
    "trunk_link": 55.0,
    "primary": 65.0,
    "primary_link": 50.0,
    "secondary": 55.0,
    "secondary_link": 45.0,
    "tertiary": 50.0,
    "tertiary_link": 40.0,
    "unclassified": 40.0,
    "residential": 40.0,
    "living_street": 15.0,
    "service": 25.0,
}
DEFAULT_LIMIT_KMH = DEFAULT_LIMIT_MPS * 3.6  # a class not in the table, and maps without road classes (the town)
# `maxspeed` zone values (country:zone), km/h: the usual European defaults
ZONE_KMH = {
    "urban": 50.0,
    "rural": 90.0,
    "motorway": 120.0,
    "trunk": 100.0,
    "living_street": 20.0,
    "walk": 7.0,
    "zone30": 30.0,
    "zone20": 20.0,
    "bicycle_road": 30.0,
}
_NUMBER = re.compile(r"^(\d+(?:\.\d+)?)\s*(km/h|kmh|kph|mph|knots)?$")
MATCH_M = 3.0  # a way whose centre-line is this near a route point may carry it [m]
MATCH_DZ_M = 1.0  # ... and whose road there is this near the route's height [m]


def parse_maxspeed(text: str | None) -> float | None:
    """A `maxspeed` value in m/s, or None where it says no number (absent, "none", "signals",
    "variable", unreadable): then the class default applies. "50;30" takes the first value."""
    if text is None:
        return None
    s = text.strip().lower().split(";")[0].strip()
    if s == "walk":
        return ZONE_KMH["walk"] * KMH
    if ":" in s:  # a zone: "de:urban", "ru:living_street", "de:zone30"
        kmh = ZONE_KMH.get(s.split(":", 1)[1])
        return None if kmh is None else kmh * KMH
    m = _NUMBER.match(s)
    if not m:
        return None
    value = float(m.group(1))
    unit = {"mph": MPH, "knots": KNOT}.get(m.group(2) or "", KMH)
    mps = value * unit
    return mps if 1.0 <= mps <= 100.0 else None


def class_limit_mps(highway: str) -> float:
    return CLASS_LIMIT_KMH.get(highway, DEFAULT_LIMIT_KMH) * KMH


def route_limits(index, z_of, waypoints: np.ndarray, closed: bool) -> np.ndarray:
    """(n_segments,) f64 the limit of each route segment [m/s]: the way under its middle.

    index: `routing.WayIndex` (ways with `speed_limit_mps`); z_of(w, s): road height of way w at arc
    length s [m]. Among the ways within MATCH_M of the middle, those whose road is within MATCH_DZ_M of
    the route's height there count, the nearest wins; with none at that height, the nearest way.
    """
    pts = np.asarray(waypoints, np.float64)
    nxt = np.roll(pts, -1, axis=0) if closed else pts[1:]
    mid = 0.5 * (pts[: len(nxt)] + nxt)
    points = shapely.points(mid[:, :2])
    limits = np.empty(len(mid))
    near_pt, near_way = index.tree.query(points, predicate="dwithin", distance=MATCH_M)
    lines = np.array(index.lines, dtype=object)
    dist = shapely.distance(points[near_pt], lines[near_way])
    at = shapely.line_locate_point(lines[near_way], points[near_pt])
    for k in range(len(mid)):
        sel = near_pt == k
        best, best_d = -1, np.inf
        for w, d, s in zip(near_way[sel], dist[sel], at[sel]):
            if abs(float(z_of(int(w), float(s))[0]) - mid[k, 2]) <= MATCH_DZ_M and d < best_d:
                best, best_d = int(w), float(d)
        if best < 0:
            best = index.nearest(mid[k, :2])[0]
        limits[k] = index.ways[best].speed_limit_mps
    return limits


__all__ = [
    "CLASS_LIMIT_KMH",
    "DEFAULT_LIMIT_KMH",
    "DEFAULT_LIMIT_MPS",
    "class_limit_mps",
    "parse_maxspeed",
    "route_limits",
]
