"""Routes on a `RoadMap`: the road graph, way lookups, via-point routes and a given spawn pose.

Explored routes (a drivable loop found on a bare extract) and the automatic spawn are in `explore`.

The graph's nodes are OSM node ids and its edges the way segments between consecutive nodes, so two
ways that cross without sharing a node (a bridge over a street) are never joined. Routes always keep
to one-way directions where the data has them (an edge's `toward` names the only node it may be
driven to), whatever the run's `rules.oneway`: the build cannot know the run's rules, and a route
the `freeze` rule would end on its first one-way street is no training loop. A via point nearest a
one-way way may also snap to a road up to ALT_SNAP_M farther (the other carriageway of a divided
road), the choice that makes the shortest route; a via route that had to leave the plain shortest
path says which one-way ways it avoided driving against in `Route.note`. Heights come from the
caller as `z_of(way, s)` (the city builder's ramp profiles) so this module knows nothing about
levels. Imports numpy, shapely, networkx, `errors` and `scenario.{corners, mesh}`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import networkx as nx
import numpy as np
import shapely
from shapely.geometry import LineString, Point

from ..errors import ScenarioError
from .corners import UTURN_DEG, resample_curved, round_corners, round_loop
from .mesh import resample_route
from .roads import RoadMap

SNAP_LIMIT_M = 50.0  # a via point or spawn farther than this from every road is an error [m]
SAMPLE_M = 5.0  # route polylines carry a height sample at least this often [m]
ALT_SNAP_M = 30.0  # a via point nearest a one-way way may snap this much farther: the other carriageway [m]
MAX_SNAPS = 8  # snaps tried per via point
SAME_SNAP_M = 2.0  # snaps closer than this to one already tried are the same [m]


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
        self.s_nodes = [
            np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(w.xy, axis=0), axis=1))]) for w in self.ways
        ]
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
    back into points with heights; `toward` is the end node a one-way segment may be driven to
    (None: both). Parallel segments keep the shorter one.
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
            toward = b if way.oneway else None  # a one-way way's nodes run in its direction (osm.py)
            if g.has_edge(a, b):
                old = g.edges[a, b]
                if old["toward"] != toward:  # drawn twice, drivable both ways between them
                    old["toward"] = toward = None
                if old["length"] <= length:
                    continue
            g.add_edge(
                a,
                b,
                length=length,
                way=w,
                s={a: float(s[k]), b: float(s[k + 1])},
                width=float(way.width_m),
                toward=toward,
            )
    return g


def drivable(edge: dict, u, v) -> bool:
    """May the edge be driven from u to v (a two-way edge, or a one-way edge in its direction)?"""
    return edge.get("toward") in (None, v)


def directed(g: nx.Graph) -> nx.DiGraph:
    """The road graph as a DiGraph: two-way edges both ways, one-way edges in their direction only."""
    dg = nx.DiGraph()
    dg.add_nodes_from(g.nodes(data=True))
    for u, v, e in g.edges(data=True):
        if drivable(e, u, v):
            dg.add_edge(u, v, **e)
        if drivable(e, v, u):
            dg.add_edge(v, u, **e)
    return dg


def _path_points(index: WayIndex, g: nx.Graph, path, z_of) -> np.ndarray:
    """(n, 3) points along a node path, sampled every SAMPLE_M with heights from z_of."""
    out = []
    for u, v in zip(path[:-1], path[1:]):
        e = g.edges[u, v]
        s0, s1 = e["s"][u], e["s"][v]
        n = max(1, int(np.ceil(abs(s1 - s0) / SAMPLE_M)))
        s = np.linspace(s0, s1, n + 1)[(1 if out else 0) :]
        out.append(np.hstack([index.point_at(e["way"], s), np.asarray(z_of(e["way"], s))[:, None]]))
    if not out:  # a one-node path: the via point itself
        xy = g.nodes[path[0]]["xy"]
        return np.array([[xy[0], xy[1], 0.0]])
    return np.vstack(out)


DEAD_END_TRIM_M = 8.0  # an open route stops this short of a dead end's cap: half a car, 1 m and a margin [m]


def trim_dead_ends(points: np.ndarray, g: nx.Graph, path: list, trim_m: float = DEAD_END_TRIM_M) -> np.ndarray:
    """An open route's points without the last trim_m before each end that is a dead end (a node of
    one edge): the road ends in a wall there, which a car started or stopped on the end would touch."""
    pts = np.asarray(points, dtype=np.float64)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts[:, :2], axis=0), axis=1))])
    lo = trim_m if g.has_node(path[0]) and g.degree(path[0]) == 1 else 0.0
    hi = s[-1] - (trim_m if g.has_node(path[-1]) and g.degree(path[-1]) == 1 else 0.0)
    if hi - lo < 2.0 * trim_m:
        return pts
    inner = pts[(s > lo) & (s < hi)]
    ends = [np.array([np.interp(q, s, pts[:, c]) for c in range(3)]) for q in (lo, hi)]
    return np.vstack([ends[0], inner, ends[1]])


def _finish(points: np.ndarray, spacing_m: float, closed: bool) -> Route:
    """The route of a centre-line polyline: its corners rounded into arcs a car drives (a loop's seam
    too; a U-turn left for the route check to refuse), then resampled, keeping the arcs, about every
    spacing_m."""
    keep = np.concatenate([[True], np.linalg.norm(np.diff(points[:, :2], axis=0), axis=1) > 1e-9])
    points = points[keep]
    if closed and len(points) >= 3:
        wp = resample_curved(round_loop(points, max_kink_deg=UTURN_DEG), spacing_m)[:-1]  # the seam point once
    elif len(points) >= 2:
        wp = resample_curved(round_corners(points, max_kink_deg=UTURN_DEG), spacing_m)
    else:
        wp = resample_route(points, spacing_m, closed)
    seg = np.linalg.norm(np.diff(np.vstack([wp, wp[:1]]) if closed else wp, axis=0)[:, :2], axis=1)
    return Route(wp, closed, float(seg.sum()))


def via_snaps(index: WayIndex, g: nx.Graph, p, n: int, source: str) -> list[tuple]:
    """[(way, distance [m], arc length [m], OSM node id or None)] via point n at p may snap to.

    The nearest way (farther than SNAP_LIMIT_M: ScenarioError naming the point, the road and the
    distance). When that way is one-way, also the junctions (graph nodes joining 3 or more edges) and
    then the nearest points of the other ways within ALT_SNAP_M farther, nearest first, each more
    than SAME_SNAP_M from those before (a point beside a junction is the junction), MAX_SNAPS in all:
    a via point at a divided road's crossing may then stand for any of its corners, and the route
    takes the one it drives through.
    """
    w, d, s = index.nearest(p)
    if d > SNAP_LIMIT_M:
        raise ScenarioError(
            f"via point {n} at ({p[0]:.1f}, {p[1]:.1f}) m is {d:.0f} m from the "
            f"nearest road '{index.name(w)}' (limit {SNAP_LIMIT_M:.0f} m)",
            file=source,
            key="route",
        )
    out = [(w, d, s, None)]
    if not index.ways[w].oneway:
        return out
    reach = min(d + ALT_SNAP_M, SNAP_LIMIT_M)
    p = np.asarray(p, dtype=np.float64)
    pt = Point(float(p[0]), float(p[1]))
    found = []
    for o in index.tree.query(pt, predicate="dwithin", distance=reach).tolist():
        so = float(index.lines[o].project(pt))
        found.append((float(index.lines[o].distance(pt)), int(o), so, None))
        way = index.ways[o]
        for k, nid in enumerate(way.node_ids.tolist()):  # its junctions within reach
            dn = float(np.linalg.norm(way.xy[k] - p))
            if dn <= reach and g.has_node(nid) and g.degree(nid) >= 3:
                found.append((dn, int(o), float(index.s_nodes[o][k]), int(nid)))
    # junctions first: a point of a way beside a junction stands for the junction
    found.sort(key=lambda f: (f[3] is None, f[0], f[1]))
    first = index.point_at(w, s)[0]
    at = next(
        (f for f in found if f[3] is not None and np.linalg.norm(index.point_at(f[1], f[2])[0] - first) <= SAME_SNAP_M),
        None,
    )
    out = [(w, d, s, None) if at is None else (at[1], d, at[2], at[3])]
    spots = [index.point_at(out[0][0], out[0][2])[0]]
    for do, o, so, nid in found:
        xy = index.point_at(o, so)[0]
        if len(out) < MAX_SNAPS and min(float(np.linalg.norm(xy - q)) for q in spots) > SAME_SNAP_M:
            out.append((o, do, so, nid))
            spots.append(xy)
    return out


def _via_graph(index: WayIndex, g: nx.Graph, snaps: list, one_way: bool) -> nx.Graph:
    """The road graph plus a node ("via", n, k) for snap k of via point n on its way segment: a
    DiGraph keeping to one-way directions (one_way) or the plain Graph; edges keep `toward`."""
    h = directed(g) if one_way else g.copy()

    def add(u, v, **e):
        if not one_way:
            h.add_edge(u, v, **e)
            return
        if drivable(e, u, v):
            h.add_edge(u, v, **e)
        if drivable(e, v, u):
            h.add_edge(v, u, **e)

    on_segment: dict[tuple[int, int], list] = {}
    for n, options in enumerate(snaps):
        for k, (w, _, s, at) in enumerate(options):
            node, way, sn = ("via", n, k), index.ways[w], index.s_nodes[w]
            h.add_node(node, xy=index.point_at(w, s)[0])
            width = float(way.width_m)
            on_node = np.flatnonzero(np.abs(sn - s) < 1e-6)
            if at is None and len(on_node):  # snapped onto a node: the route passes the node
                at = int(way.node_ids[on_node[0]])
            if at is not None:
                add(at, node, length=0.0, way=w, s={at: s, node: s}, width=width, toward=None)
                continue
            seg = index.segment_at(w, s)
            a, b = int(way.node_ids[seg]), int(way.node_ids[seg + 1])
            add(
                a,
                node,
                length=abs(s - sn[seg]),
                way=w,
                s={a: float(sn[seg]), node: s},
                width=width,
                toward=node if way.oneway else None,
            )
            add(
                node,
                b,
                length=abs(sn[seg + 1] - s),
                way=w,
                s={node: s, b: float(sn[seg + 1])},
                width=width,
                toward=b if way.oneway else None,
            )
            on_segment.setdefault((w, seg), []).append((s, node))
    for (w, _), items in on_segment.items():  # two via points on one segment: join them directly
        items.sort()
        for (sa, a), (sb, b) in zip(items[:-1], items[1:]):
            add(
                a,
                b,
                length=sb - sa,
                way=w,
                s={a: sa, b: sb},
                width=float(index.ways[w].width_m),
                toward=b if index.ways[w].oneway else None,
            )
    return h


def _shortest_choice(h: nx.Graph, counts: list[int], closed: bool) -> tuple[float, tuple]:
    """(length [m], snap per via point) of the shortest route through the via points in order, one
    snap each (a loop returns to the snap it left); (inf, ()) when none joins them all."""
    dist: dict = {}

    def d(a, b):
        if a not in dist:
            dist[a] = nx.single_source_dijkstra_path_length(h, ("via", *a), weight="length")
        return dist[a].get(("via", *b), math.inf)

    best = (math.inf, ())
    for k0 in range(counts[0]) if closed else [None]:
        cost = {k: (0.0, (k,)) for k in ([k0] if closed else range(counts[0]))}
        for n in range(1, len(counts)):
            cost = {
                k: min((c + d((n - 1, j), (n, k)), seq + (k,)) for j, (c, seq) in cost.items())
                for k in range(counts[n])
            }
        if closed:
            cost = {k: (c + d((len(counts) - 1, k), (0, k0)), seq) for k, (c, seq) in cost.items()}
        best = min(best, min(cost.values()))
    return best


def _against(h: nx.Graph, path: list, index: WayIndex) -> list[str]:
    """The one-way ways a node path drives against their direction, by name in path order:
    "'North Tampa Street' (ways 1, 2)"."""
    ids: dict[str, list] = {}
    for u, v in zip(path[:-1], path[1:]):
        e = h.edges[u, v]
        if not drivable(e, u, v):
            way = index.ways[e["way"]]
            seen = ids.setdefault(way.name or index.name(e["way"]), [])
            if way.id not in seen:
                seen.append(way.id)
    return [f"'{name}' (way{'s' if len(w) > 1 else ''} {', '.join(map(str, w))})" for name, w in ids.items()]


def route_via(
    roadmap: RoadMap,
    via_xy,
    spacing_m: float = 10.0,
    closed: bool | None = None,
    *,
    z_of=_flat,
    index: WayIndex | None = None,
    graph: nx.Graph | None = None,
) -> Route:
    """Join via points (n, 2) [m] by shortest paths along the roads that keep to one-way directions,
    resampled every spacing_m.

    Each via point snaps as `via_snaps` says; of several snaps, the ones giving the shortest route.
    closed=None closes the loop when the last via point equals the first. A route longer than the
    plain shortest one because that drove one-way ways against their direction names them in its note;
    one that cannot keep to one-way directions at all is a ScenarioError naming the leg and the way.
    """
    index = index or WayIndex(roadmap)
    g = graph or road_graph(index)
    via = np.asarray(via_xy, dtype=np.float64).reshape(-1, 2)
    if len(via) < 2:
        raise ScenarioError("a route needs at least two via points", file=roadmap.source, key="route")
    if closed is None:
        closed = len(via) > 2 and float(np.linalg.norm(via[0] - via[-1])) < 1.0
    if closed and np.linalg.norm(via[0] - via[-1]) < 1.0:
        via = via[:-1]
    closed = bool(closed)
    snaps = [via_snaps(index, g, p, n, roadmap.source) for n, p in enumerate(via)]
    h = _via_graph(index, g, snaps, one_way=True)
    legs = list(range(len(via))) + ([0] if closed else [])
    length, choice = _shortest_choice(h, [len(s) for s in snaps], closed)
    has_oneway = any(e.get("toward") is not None for _, _, e in g.edges(data=True))
    plain = _via_graph(index, g, [s[:1] for s in snaps], one_way=False) if has_oneway else None
    if not choice:
        for a, b in zip(legs[:-1], legs[1:]):
            if any(
                nx.has_path(h, ("via", a, i), ("via", b, j)) for i in range(len(snaps[a])) for j in range(len(snaps[b]))
            ):
                continue
            ends = ("via", a, 0), ("via", b, 0)
            if plain is not None and nx.has_path(plain, *ends):
                names = _against(plain, nx.shortest_path(plain, *ends, weight="length"), index)
                raise ScenarioError(
                    f"the route cannot join via point {a} to via point {b} keeping to one-way "
                    f"directions: the roads between them drive {', '.join(names)} against its "
                    f"direction",
                    file=roadmap.source,
                    key="route",
                )
            raise ScenarioError(
                f"the route cannot join via point {a} to via point {b}: no road connects them",
                file=roadmap.source,
                key="route",
            )
        raise ScenarioError(
            "the route cannot close its loop keeping to one-way directions", file=roadmap.source, key="route"
        )
    nodes = [("via", n, k) for n, k in enumerate(choice)]
    stops = nodes + ([nodes[0]] if closed else [])
    path: list = [stops[0]]
    for a, b in zip(stops[:-1], stops[1:]):
        path.extend(nx.shortest_path(h, a, b, weight="length")[1:])
    note = ""
    if plain is not None:
        stops0 = [("via", n, 0) for n in legs]
        plain_path = [stops0[0]]
        for a, b in zip(stops0[:-1], stops0[1:]):
            plain_path.extend(nx.shortest_path(plain, a, b, weight="length")[1:])
        names = _against(plain, plain_path, index)
        plain_m = sum(plain.edges[u, v]["length"] for u, v in zip(plain_path[:-1], plain_path[1:]))
        if names and length > plain_m + 1.0:
            note = (
                f"keeps to one-way directions: the shortest route through the via points drives "
                f"{', '.join(names)} against them; this one is {length - plain_m:.0f} m longer"
            )
    path = drop_spurs(path, closed)
    points = _path_points(index, h, path, z_of)
    if closed:
        points = points[:-1]
    return replace(_finish(points, spacing_m, closed), note=note)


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


def snap_spawn(
    roadmap: RoadMap, x: float, y: float, heading_rad: float, *, z_of=_flat, index: WayIndex | None = None
) -> np.ndarray:
    """(1, 4) a given spawn pose with z from its nearest road; farther than 50 m: ScenarioError."""
    index = index or WayIndex(roadmap)
    w, d, s = index.nearest((x, y))
    if d > SNAP_LIMIT_M:
        raise ScenarioError(
            f"spawn at ({x:.1f}, {y:.1f}) m is {d:.0f} m from the nearest road "
            f"'{index.name(w)}' (limit {SNAP_LIMIT_M:.0f} m)",
            file=roadmap.source,
            key="spawn",
        )
    return np.array([[x, y, float(np.asarray(z_of(w, np.array([s])))[0]), heading_rad]])


__all__ = [
    "Route",
    "WayIndex",
    "road_graph",
    "directed",
    "drivable",
    "route_via",
    "via_snaps",
    "snap_spawn",
    "SNAP_LIMIT_M",
]
