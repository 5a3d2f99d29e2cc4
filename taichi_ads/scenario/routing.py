"""Routes and spawns on a `RoadMap`: the road graph, via-point routes, an explored loop, a spawn pose.

The graph's nodes are OSM node ids and its edges the way segments between consecutive nodes, so two
ways that cross without sharing a node (a bridge over a street) are never joined. Routing ignores
`oneway`: a training loop may use a one-way street against its direction, as the thesis's routes
did. Heights come from the caller as `z_of(way, s)` (the city builder's ramp profiles) so this
module knows nothing about levels. Imports numpy, shapely, networkx, `errors` and `scenario.mesh`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import networkx as nx
import numpy as np
import shapely
from shapely.geometry import LineString, Point

from ..errors import ScenarioError
from .mesh import resample_route
from .roads import RoadMap

SNAP_LIMIT_M = 50.0  # a via point or spawn farther than this from every road is an error [m]
SAMPLE_M = 5.0  # route polylines carry a height sample at least this often [m]
EXPLORE_LOOP_M = (1000.0, 3000.0)  # preferred length of an explored loop [m]
EXPLORE_RADIUS_M = 700.0  # explore junctions within this distance of the centre [m]
EXPLORE_MAX_HOPS = 16  # longest loop searched, in junction-to-junction edges
EXPLORE_BUDGET = 20000  # cycles examined at most
EXPLORE_BUDGET_S = 3.0  # ... or seconds spent at most
EXPLORE_MIN_ROUNDNESS = 0.02  # enclosed area / length^2 below this is a thin loop (a square: 0.0625)


def _flat(way: int, s: np.ndarray) -> np.ndarray:
    return np.zeros(len(np.atleast_1d(s)))


@dataclass(frozen=True)
class Route:
    """Resampled waypoints with heights, and whether they close into a loop."""

    waypoints: np.ndarray  # (n, 3) f64 x, y, z [m]
    closed: bool
    length_m: float


class WayIndex:
    """Each way's centre-line, arc length at its nodes, and an STRtree for nearest-road queries."""

    def __init__(self, roadmap: RoadMap):
        self.roadmap = roadmap
        self.ways = roadmap.ways
        self.lines = [LineString(np.asarray(w.xy, dtype=np.float64)) for w in self.ways]
        self.s_nodes = [np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(w.xy, axis=0), axis=1))])
                        for w in self.ways]
        self.tree = shapely.STRtree(self.lines)

    def nearest(self, xy) -> tuple[int, float, float]:
        """(way index, distance [m], arc length along that way [m]) of the road nearest xy."""
        p = Point(float(xy[0]), float(xy[1]))
        w = int(self.tree.query_nearest(p)[0])
        return w, float(self.lines[w].distance(p)), float(self.lines[w].project(p))

    def point_at(self, w: int, s) -> np.ndarray:
        """(n, 2) positions at arc lengths s along way w."""
        s = np.atleast_1d(np.asarray(s, dtype=np.float64))
        xy = self.ways[w].xy
        return np.stack([np.interp(s, self.s_nodes[w], xy[:, 0]), np.interp(s, self.s_nodes[w], xy[:, 1])], 1)

    def segment_at(self, w: int, s: float) -> int:
        k = int(np.searchsorted(self.s_nodes[w], s, side="right")) - 1
        return min(max(k, 0), len(self.s_nodes[w]) - 2)

    def name(self, w: int) -> str:
        way = self.ways[w]
        return way.name or f"unnamed {way.highway} (way {way.id})"


def road_graph(index: WayIndex) -> nx.Graph:
    """Nodes: OSM node ids (attribute xy); edges: way segments with length [m], way and arc lengths.

    Edge attribute `s` maps each end node to its arc length along `way`, so a path can be turned
    back into points with heights. Parallel segments keep the shorter one.
    """
    g = nx.Graph()
    for w, way in enumerate(index.ways):
        s = index.s_nodes[w]
        for k in range(len(way.node_ids) - 1):
            a, b = int(way.node_ids[k]), int(way.node_ids[k + 1])
            length = float(s[k + 1] - s[k])
            if a == b:
                continue
            g.add_node(a, xy=way.xy[k])
            g.add_node(b, xy=way.xy[k + 1])
            if g.has_edge(a, b) and g.edges[a, b]["length"] <= length:
                continue
            g.add_edge(a, b, length=length, way=w, s={a: float(s[k]), b: float(s[k + 1])},
                       width=float(way.width_m))
    return g


def _path_points(index: WayIndex, g: nx.Graph, path, z_of) -> np.ndarray:
    """(n, 3) points along a node path, sampled every SAMPLE_M with heights from z_of."""
    out = []
    for u, v in zip(path[:-1], path[1:]):
        e = g.edges[u, v]
        s0, s1 = e["s"][u], e["s"][v]
        n = max(1, int(np.ceil(abs(s1 - s0) / SAMPLE_M)))
        s = np.linspace(s0, s1, n + 1)[(1 if out else 0):]
        out.append(np.hstack([index.point_at(e["way"], s), np.asarray(z_of(e["way"], s))[:, None]]))
    if not out:  # a one-node path: the via point itself
        xy = g.nodes[path[0]]["xy"]
        return np.array([[xy[0], xy[1], 0.0]])
    return np.vstack(out)


def _finish(points: np.ndarray, spacing_m: float, closed: bool) -> Route:
    keep = np.concatenate([[True], np.linalg.norm(np.diff(points[:, :2], axis=0), axis=1) > 1e-9])
    wp = resample_route(points[keep], spacing_m, closed)
    seg = np.linalg.norm(np.diff(np.vstack([wp, wp[:1]]) if closed else wp, axis=0)[:, :2], axis=1)
    return Route(wp, closed, float(seg.sum()))


def route_via(roadmap: RoadMap, via_xy, spacing_m: float = 10.0, closed: bool | None = None, *,
              z_of=_flat, index: WayIndex | None = None, graph: nx.Graph | None = None) -> Route:
    """Join via points (n, 2) [m] by shortest paths along the roads, resampled every spacing_m.

    Each via point snaps to the nearest way (farther than 50 m: ScenarioError naming the point, the
    road and the distance). closed=None closes the loop when the last via point equals the first.
    """
    index = index or WayIndex(roadmap)
    g = (graph or road_graph(index)).copy()
    via = np.asarray(via_xy, dtype=np.float64).reshape(-1, 2)
    if len(via) < 2:
        raise ScenarioError("a route needs at least two via points", file=roadmap.source, key="route")
    if closed is None:
        closed = len(via) > 2 and float(np.linalg.norm(via[0] - via[-1])) < 1.0
    if closed and np.linalg.norm(via[0] - via[-1]) < 1.0:
        via = via[:-1]
    on_segment: dict[tuple[int, int], list] = {}
    for n, p in enumerate(via):
        w, d, s = index.nearest(p)
        if d > SNAP_LIMIT_M:
            raise ScenarioError(f"via point {n} at ({p[0]:.1f}, {p[1]:.1f}) m is {d:.0f} m from the "
                                f"nearest road '{index.name(w)}' (limit {SNAP_LIMIT_M:.0f} m)",
                                file=roadmap.source, key="route")
        k = index.segment_at(w, s)
        node = ("via", n)
        g.add_node(node, xy=index.point_at(w, s)[0])
        ids, sn = index.ways[w].node_ids, index.s_nodes[w]
        for end in (k, k + 1):
            a = int(ids[end])
            g.add_edge(node, a, length=abs(sn[end] - s), way=w, s={node: s, a: float(sn[end])})
        on_segment.setdefault((w, k), []).append((s, node))
    for (w, _), items in on_segment.items():  # two via points on one segment: join them directly
        items.sort()
        for (sa, a), (sb, b) in zip(items[:-1], items[1:]):
            g.add_edge(a, b, length=sb - sa, way=w, s={a: sa, b: sb})
    legs = list(range(len(via))) + ([0] if closed else [])
    path: list = [("via", 0)]
    for a, b in zip(legs[:-1], legs[1:]):
        try:
            leg = nx.shortest_path(g, ("via", a), ("via", b), weight="length")
        except nx.NetworkXNoPath:
            raise ScenarioError(f"the route cannot join via point {a} to via point {b}: no road "
                                f"connects them", file=roadmap.source, key="route") from None
        path.extend(leg[1:])
    points = _path_points(index, g, path, z_of)
    if closed:
        points = points[:-1]
    return _finish(points, spacing_m, bool(closed))


def _junction_graph(g: nx.Graph) -> nx.Graph:
    """Contract chains of degree-2 nodes: edges carry the node path, length and mean width."""
    junctions = {n for n in g if g.degree(n) != 2}
    j = nx.Graph()
    seen = set()
    for u in junctions:
        for first in g.neighbors(u):
            if (u, first) in seen:
                continue
            path, prev, cur = [u, first], u, first
            while cur not in junctions:  # degree 2: exactly one way on
                prev, cur = cur, next(n for n in g.neighbors(cur) if n != prev)
                path.append(cur)
            seen.add((u, first))
            seen.add((cur, prev))
            if cur not in junctions or cur == u:
                continue  # a ring hanging off one junction: not a loop between junctions
            length = sum(g.edges[a, b]["length"] for a, b in zip(path[:-1], path[1:]))
            width = sum(g.edges[a, b]["length"] * g.edges[a, b]["width"]
                        for a, b in zip(path[:-1], path[1:])) / max(length, 1e-9)
            if not j.has_edge(u, cur) or j.edges[u, cur]["length"] > length:
                j.add_edge(u, cur, length=length, width=width, path=path)
    return j


def _expand(j: nx.Graph, nodes) -> list:
    """OSM node path of a junction walk."""
    out = [nodes[0]]
    for a, b in zip(nodes[:-1], nodes[1:]):
        p = j.edges[a, b]["path"]
        out.extend((p if p[0] == a else p[::-1])[1:])
    return out


def explore_route(roadmap: RoadMap, spacing_m: float = 10.0, *, centre=None, z_of=_flat,
                  index: WayIndex | None = None, graph: nx.Graph | None = None) -> Route:
    """The best simple loop near the centre: 1-3 km preferred, then wide roads; else the longest path.

    A bounded search (at most EXPLORE_MAX_HOPS junction edges, EXPLORE_BUDGET cycles) over the
    junctions within EXPLORE_RADIUS_M of the centre, so its cost does not grow with the map.
    """
    index = index or WayIndex(roadmap)
    g = graph or road_graph(index)
    if g.number_of_edges() == 0:
        raise ScenarioError("no drivable road to explore", file=roadmap.source, key="route")
    xy = np.array([g.nodes[n]["xy"] for n in g])
    centre = np.asarray(centre if centre is not None else 0.5 * (xy.min(0) + xy.max(0)), dtype=np.float64)
    j = _junction_graph(g)
    near = [n for n in j if np.linalg.norm(g.nodes[n]["xy"] - centre) <= EXPLORE_RADIUS_M]
    sub = j.subgraph(near)
    lo, hi = EXPLORE_LOOP_M
    best, best_key = None, None
    t0 = time.perf_counter()
    for n, cyc in enumerate(nx.simple_cycles(sub, length_bound=EXPLORE_MAX_HOPS)):
        if n >= EXPLORE_BUDGET or time.perf_counter() - t0 > EXPLORE_BUDGET_S:
            break
        if len(cyc) < 3:
            continue
        ring = cyc + cyc[:1]
        edges = [sub.edges[a, b] for a, b in zip(ring[:-1], ring[1:])]
        length = sum(e["length"] for e in edges)
        width = sum(e["length"] * e["width"] for e in edges) / length
        off = max(lo - length, length - hi, 0.0) / lo  # 0 inside the preferred range
        ring_xy = np.array([g.nodes[n]["xy"] for n in _expand(sub, ring)])
        x, y = ring_xy[:, 0], ring_xy[:, 1]
        enclosed = 0.5 * abs(float(np.dot(x[:-1], y[1:]) - np.dot(x[1:], y[:-1])))
        thin = enclosed < EXPLORE_MIN_ROUNDNESS * length**2  # e.g. the two halves of a dual carriageway
        key = (thin, round(off, 2), -round(width, 1), -length)
        if best_key is None or key < best_key:
            best, best_key = ring, key
    if best is not None:
        path = _expand(sub, best)
        points = _path_points(index, g, path, z_of)[:-1]
        return _finish(points, spacing_m, True)
    # no loop: the longest shortest path through the centre's component (double sweep)
    start = min(g, key=lambda n: float(np.linalg.norm(g.nodes[n]["xy"] - centre)))
    far = nx.single_source_dijkstra_path_length(g, start, weight="length")
    a = max(far, key=far.get)
    dist, paths = nx.single_source_dijkstra(g, a, weight="length")
    b = max(dist, key=dist.get)
    if a == b:
        raise ScenarioError("the road network near the centre has no path to drive", file=roadmap.source,
                            key="route")
    return _finish(_path_points(index, g, paths[b], z_of), spacing_m, False)


def auto_spawn(roadmap: RoadMap, *, route: Route | None = None, centre=None, z_of=_flat,
               index: WayIndex | None = None, near_m: float = 300.0) -> np.ndarray:
    """(1, 4) spawn x, y, z, heading: on the widest road among those nearest the centre.

    "Nearest" means within near_m of the nearest road's distance. With a route the spawn sits on a
    route waypoint (heading along the route), so the car starts on the course it is scored on.
    """
    index = index or WayIndex(roadmap)
    if centre is None:
        allxy = np.vstack([w.xy for w in index.ways])
        centre = 0.5 * (allxy.min(0) + allxy.max(0))
    centre = np.asarray(centre, dtype=np.float64)
    if route is not None:
        wp = route.waypoints
        d = np.linalg.norm(wp[:, :2] - centre, axis=1)
        width = np.array([index.ways[index.nearest(p)[0]].width_m for p in wp[:, :2]])
        cand = np.flatnonzero(d <= d.min() + near_m)
        k = int(min(cand, key=lambda i: (-width[i], d[i])))
        nxt = wp[(k + 1) % len(wp)] if (route.closed or k + 1 < len(wp)) else 2 * wp[k] - wp[k - 1]
        heading = float(np.arctan2(nxt[1] - wp[k, 1], nxt[0] - wp[k, 0]))
        return np.array([[wp[k, 0], wp[k, 1], wp[k, 2], heading]])
    c = Point(*centre)
    d = np.array([ln.distance(c) for ln in index.lines])
    cand = np.flatnonzero(d <= d.min() + near_m)
    w = int(min(cand, key=lambda i: (-index.ways[i].width_m, d[i])))
    length = index.s_nodes[w][-1]
    s = float(np.clip(index.lines[w].project(c), min(1.0, length / 2), max(length - 1.0, length / 2)))
    p0, p1 = index.point_at(w, [s - 0.5, s + 0.5])
    heading = float(np.arctan2(p1[1] - p0[1], p1[0] - p0[0]))
    p = index.point_at(w, s)[0]
    return np.array([[p[0], p[1], float(np.asarray(z_of(w, np.array([s])))[0]), heading]])


def snap_spawn(roadmap: RoadMap, x: float, y: float, heading_rad: float, *, z_of=_flat,
               index: WayIndex | None = None) -> np.ndarray:
    """(1, 4) a given spawn pose with z from its nearest road; farther than 50 m: ScenarioError."""
    index = index or WayIndex(roadmap)
    w, d, s = index.nearest((x, y))
    if d > SNAP_LIMIT_M:
        raise ScenarioError(f"spawn at ({x:.1f}, {y:.1f}) m is {d:.0f} m from the nearest road "
                            f"'{index.name(w)}' (limit {SNAP_LIMIT_M:.0f} m)", file=roadmap.source,
                            key="spawn")
    return np.array([[x, y, float(np.asarray(z_of(w, np.array([s])))[0]), heading_rad]])


__all__ = ["Route", "WayIndex", "road_graph", "route_via", "explore_route", "auto_spawn", "snap_spawn",
           "SNAP_LIMIT_M"]