"""Routes on a `RoadMap`: the road graph, way lookups, via-point routes and a given spawn pose.

Explored routes (a drivable loop found on a bare extract) and the automatic spawn are in `explore`.

The graph's nodes are OSM node ids and its edges the way segments between consecutive nodes, so two
ways that cross without sharing a node (a bridge over a street) are never joined. Routing ignores
`oneway`: a training loop may use a one-way street against its direction, as the thesis's routes
did. Heights come from the caller as `z_of(way, s)` (the city builder's ramp profiles) so this
module knows nothing about levels. Imports numpy, shapely, networkx, `errors` and `scenario.mesh`.
"""

from __future__ import annotations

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


def _flat(way: int, s: np.ndarray) -> np.ndarray:
    return np.zeros(len(np.atleast_1d(s)))


@dataclass(frozen=True)
class Route:
    """Resampled waypoints with heights, whether they close into a loop, and why an explored route
    is not the loop that was asked for (empty when it is)."""

    waypoints: np.ndarray  # (n, 3) f64 x, y, z [m]
    closed: bool
    length_m: float
    note: str = ""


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
    path = drop_spurs(path, bool(closed))
    points = _path_points(index, g, path, z_of)
    if closed:
        points = points[:-1]
    return _finish(points, spacing_m, bool(closed))


def drop_spurs(path: list, closed: bool) -> list:
    """The node path without out-and-back spurs (... a, b, a ... -> ... a ...), which a via point
    snapped just past a junction makes and no car can drive (a U-turn on the spot). A loop's path
    ends where it starts and is reduced cyclically, starting where it did (or at the spur's base when
    its start was the tip); it keeps at least 3 nodes."""
    nodes = list(path[:-1]) if closed else list(path)
    changed = True
    while changed and len(nodes) > 3:
        changed = False
        n = len(nodes)
        for i in range(n if closed else n - 1):
            if not closed and i == 0:
                continue
            prev, nxt = nodes[(i - 1) % n], nodes[(i + 1) % n]
            if prev == nxt:  # drop the tip and one copy of its base, keeping the loop's start
                drop = {0, n - 1} if i == 0 else {i, i - 1} if i == n - 1 else {i, i + 1}
                nodes = [x for j, x in enumerate(nodes) if j not in drop]
                changed = True
                break
    return nodes + nodes[:1] if closed else nodes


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


__all__ = ["Route", "WayIndex", "road_graph", "route_via", "snap_spawn", "SNAP_LIMIT_M"]
