"""Places along a scenario's route, to say where a run stopped: junctions with their street names,
the route's turns, and the street under a point.

A `Scenario` carries no street names, so they are read again from the scenario's own source: the
road centre-lines of a `kind: roads` file (the built-in town) or the ways of an OSM extract (their
`name`, else `ref`, else the highway class), in the scenario's metric frame. Where neither can be
read (a bare extract that moved, a scenario built in code) only the route's turns are known, and
`Places.names` says why. Imports the scenario package (NumPy, shapely; never Taichi).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import LineString, Point

from ..scenario.core import Scenario
from ..scenario.spawns import point_at, project_on_route

NEAR_ROUTE_M = 15.0  # a junction this close to the route is one of its junctions [m]
ON_ROUTE_M = 30.0  # a street runs along the route where this much of the route lies within 5 m of it [m]
UNNAMED = "an unnamed "  # how a way without a name or ref is called (followed by its highway class)
JUNCTION_MERGE_M = 25.0  # junctions of the same two streets closer than this along the route are one [m]
TURN_SPAN_M = 25.0  # a turn is the heading change between the route 25 m behind and 25 m ahead [m]
TURN_MIN_DEG = 30.0  # smaller changes of heading are bends, not turns [deg]


@dataclass
class Places:
    """A route's junctions (two differently named streets meeting within NEAR_ROUTE_M of it, one of them
    running along it) and turns, each at its arc length along the route [m]."""

    scenario: Scenario
    junctions: list[tuple[float, str]]  # (s [m], "A / B") sorted by s
    turns: list[tuple[float, float]]  # (s [m], heading change [deg], left positive) sorted by s
    streets: list[tuple[str, LineString]] = field(default_factory=list)  # named centre-lines
    names: str = ""  # where the street names came from, or why there are none

    def street_at(self, x: float, y: float) -> str | None:
        if not self.streets:
            return None
        d = shapely.distance(np.array([ln for _, ln in self.streets]), Point(float(x), float(y)))
        return self.streets[int(np.argmin(d))][0]

    def describe(self, s: float, x: float | None = None, y: float | None = None) -> str:
        """'612 m along the route (of 1003 m), on Main Street; nearest junction ...; nearest turn ...'."""
        length = self.scenario.route_length_m
        if self.scenario.route_closed:
            s = s % length
        parts = [f"{s:.0f} m along the route (of {length:.0f} m)"]
        if x is None:
            (x, y, _), _ = point_at(self.scenario, s)
        street = self.street_at(x, y)
        if street:
            parts[0] += f", on {street}"
        named = [j for j in self.junctions if UNNAMED not in j[1]] or self.junctions
        if named:
            js, jname = min(named, key=lambda j: abs(self._ahead(s, j[0])))
            parts.append(f"nearest route junction {jname} at {js:.0f} m ({_rel(self._ahead(s, js))})")
        if self.turns:
            ts, deg = min(self.turns, key=lambda t: abs(self._ahead(s, t[0])))
            side = "left" if deg > 0 else "right"
            parts.append(f"nearest route turn {abs(deg):.0f} deg {side} at {ts:.0f} m ({_rel(self._ahead(s, ts))})")
        return "; ".join(parts)

    def _ahead(self, s: float, target: float) -> float:
        """Metres from s to target along the route (negative: behind); shortest way round a loop."""
        d = target - s
        if self.scenario.route_closed:
            length = self.scenario.route_length_m
            d = (d + length / 2) % length - length / 2
        return d


def _rel(d: float) -> str:
    if abs(d) < 0.5:
        return "here"
    return f"{abs(d):.0f} m {'ahead' if d > 0 else 'behind'}"


def route_turns(sc: Scenario) -> list[tuple[float, float]]:
    """Where the route's heading changes by more than TURN_MIN_DEG over +-TURN_SPAN_M: the local
    maxima of the change, each with its signed size [deg] (left positive)."""
    length = sc.route_length_m
    step = 2.0
    s = np.arange(0.0, length, step)
    if len(s) < 3:
        return []

    def points(at):
        return np.array([point_at(sc, v)[0][:2] for v in at])

    behind = points(s - TURN_SPAN_M) if sc.route_closed else points(np.maximum(s - TURN_SPAN_M, 0.0))
    here = points(s)
    ahead = points(s + TURN_SPAN_M) if sc.route_closed else points(np.minimum(s + TURN_SPAN_M, length))
    h0 = np.arctan2(*(here - behind).T[::-1])
    h1 = np.arctan2(*(ahead - here).T[::-1])
    change = np.degrees((h1 - h0 + np.pi) % (2 * np.pi) - np.pi)
    mag = np.abs(change)
    out = []
    for i in range(len(s)):
        lo, hi = max(0, i - int(TURN_SPAN_M / step)), min(len(s), i + int(TURN_SPAN_M / step) + 1)
        if mag[i] >= TURN_MIN_DEG and mag[i] == mag[lo:hi].max() and not (out and s[i] - out[-1][0] < 2 * TURN_SPAN_M):
            out.append((float(s[i]), float(change[i])))
    return out


def _named_lines(sc: Scenario, ref: str) -> tuple[list[tuple[str, LineString, np.ndarray | None]], str]:
    """[(name, centre-line, OSM node ids or None)] of the scenario's source, and where they came from."""
    from ..errors import ScenarioError
    from ..scenario import cities, store

    try:
        path = store.resolve_scenario_path(ref)
        if cities.is_osm_path(path):
            spec, osm = {"source": str(path)}, path
        else:
            spec = store.read_spec(path)
            osm = None
        if spec.get("kind", "roads") == "roads" and osm is None:
            from ..scenario.town import read_roads

            roads = read_roads(path)
            return [
                (r.name, LineString(np.asarray(r.points)[:, :2]), None) for r in roads
            ], f"road names from {path.name}"
        source = osm or cities.find_source(spec, path)
        if source is None:
            return [], f"no street names: the extract {spec.get('source')!r} was not found"
        from ..scenario.osm import read_osm

        kw = {"classes": spec["highway_classes"]} if spec.get("highway_classes") else {}
        origin = (sc.metadata.get("origin_lat"), sc.metadata.get("origin_lon"))
        roadmap = read_osm(
            source,
            bbox=None if osm else cities.spec_bbox(spec, path),
            origin=origin if None not in origin else None,
            **kw,
        )
        lines = [
            (w.name or f"{UNNAMED}{w.highway} road", LineString(w.xy), np.asarray(w.node_ids))
            for w in roadmap.ways
            if len(w.xy) >= 2
        ]
        return lines, f"street names from OpenStreetMap ({Path(source).name})"
    except (ScenarioError, OSError, ValueError) as exc:
        return [], f"no street names: {getattr(exc, 'message', exc)}"


def _junction_points(lines) -> list[tuple[np.ndarray, str, str]]:
    """(x, y), street A, street B of every place two differently named streets meet: a shared OSM node,
    else where their centre-lines cross or touch (within 1 m)."""
    out = []
    if lines and lines[0][2] is not None:
        first: dict[int, tuple[int, int]] = {}
        for i, (_, ln, ids) in enumerate(lines):
            xy = np.asarray(ln.coords)
            for j, nid in enumerate(ids):
                if nid in first and lines[first[nid][0]][0] != lines[i][0]:
                    out.append((xy[j], lines[first[nid][0]][0], lines[i][0]))
                first.setdefault(int(nid), (i, j))
        return out
    for i in range(len(lines)):
        for j in range(i + 1, len(lines)):
            (na, a, _), (nb, b, _) = lines[i], lines[j]
            if na == nb or a.distance(b) > 1.0:
                continue
            hit = a.intersection(b)
            pts = [np.asarray(g.coords[0]) for g in getattr(hit, "geoms", [hit]) if g.geom_type == "Point"]
            if not pts:
                pa, pb = shapely.ops.nearest_points(a, b)
                pts = [(np.asarray(pa.coords[0]) + np.asarray(pb.coords[0])) / 2]
            out += [(p, na, nb) for p in pts]
    return out


def route_places(sc: Scenario, ref: str) -> Places:
    """The junctions along `sc`'s route (named from its source), its turns, and the named streets."""
    import shapely.ops  # noqa: F401  (nearest_points)

    lines, names = _named_lines(sc, ref)
    route = LineString(np.vstack([sc.route[:, :2], sc.route[:1, :2]]) if sc.route_closed else sc.route[:, :2])
    near = [item for item in lines if item[1].distance(route) <= NEAR_ROUTE_M]
    along = {name for name, ln, _ in near if route.intersection(ln.buffer(5.0)).length >= ON_ROUTE_M}
    found = []
    for p, a, b in _junction_points(near):
        if route.distance(Point(p)) > NEAR_ROUTE_M or not ({a, b} & along):
            continue  # a crossing of two side streets beside the route is not one of its junctions
        _, s = project_on_route(sc, float(p[0]), float(p[1]))
        found.append((s, " / ".join(sorted((a, b)))))
    found.sort()
    junctions: list[tuple[float, str]] = []
    for s, name in found:
        if any(n == name and abs(s - t) < JUNCTION_MERGE_M for t, n in junctions):
            continue
        junctions.append((s, name))
    return Places(sc, junctions, route_turns(sc), [(n, ln) for n, ln, _ in near], names)
