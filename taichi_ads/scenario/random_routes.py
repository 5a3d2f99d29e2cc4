"""Random routes on a road map: `route: {random: {count: N, length_m: L, seed: S}}`.

N origin-destination routes of L metres on the drivable graph, keeping to one-way directions and the
extract's turn restrictions (`type=restriction`: a drawn path that breaks one is drawn again), drawn
from the seed alone (the same N routes on every machine): an origin node at random, then at random one
of the road edges where a shortest drive from it reaches L metres; the route ends there. Corners are
rounded into arcs a car can drive (`corners`). Each route must pass the builder's route check (`accept`,
`route_check`) and the explorer's turn rule; a failing one is drawn again, at most MAX_TRIES_PER_ROUTE
times per route. Every route starts on the road heading along itself (its own spawn). Imports numpy,
networkx, `errors` and `scenario.{corners, explore, roads, routing}`.
"""

from __future__ import annotations

import networkx as nx
import numpy as np

from ..errors import ScenarioError
from .corners import resample_curved, round_corners
from .explore import MAX_TURN_DEG, max_turn_deg
from .roads import RoadMap
from .routing import Route, WayIndex, _flat, _path_points, directed, drop_spurs, road_graph, trim_dead_ends

MAX_TRIES_PER_ROUTE = 40  # draws per wanted route before giving up
RANDOM_COUNT_RANGE = (1, 1000)  # allowed route.random.count
RANDOM_LENGTH_RANGE_M = (50.0, 20000.0)  # allowed route.random.length_m [m]
HEADING_SPAN_M = 5.0  # a route's spawn heads along its first HEADING_SPAN_M [m]
START_IN_M = 8.0  # a route starts this far along its first road: a car on it is clear of the junction [m]
RANDOM_CLEARANCE_M = 1.5  # drawn freely, random routes keep this far from walls (the check asks 1 m) [m]


def _start_in(points: np.ndarray, start_m: float = START_IN_M) -> np.ndarray:
    """The points from start_m along on (a car spawned at a junction node overhangs its kerbs)."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points[:, :2], axis=0), axis=1))])
    if s[-1] <= 3.0 * start_m:
        return points
    first = np.array([np.interp(start_m, s, points[:, c]) for c in range(3)])
    return np.vstack([first, points[s > start_m]])


def strongly_connected_core(g: nx.Graph) -> nx.DiGraph:
    """The directed road graph's largest strongly connected part: from any of its nodes a car can reach
    every other and come back, so no route starts or ends in a one-way trap."""
    dg = directed(g)
    if dg.number_of_nodes() == 0:
        return dg
    core = max(nx.strongly_connected_components(dg), key=lambda c: (len(c), min(c)))
    return dg.subgraph(core).copy()


def route_spawn(rt: Route) -> np.ndarray:
    """(4,) x, y, z [m], heading [rad] at the route's start, heading along its first HEADING_SPAN_M."""
    wp = rt.waypoints
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(wp[:, :2], axis=0), axis=1))])
    ahead = np.array([np.interp(HEADING_SPAN_M, s, wp[:, 0]), np.interp(HEADING_SPAN_M, s, wp[:, 1])])
    d = ahead - wp[0, :2]
    return np.array([wp[0, 0], wp[0, 1], wp[0, 2], float(np.arctan2(d[1], d[0]))])


def breaks_restriction(path: list, g: nx.Graph, index: WayIndex, banned: set, only: dict) -> bool:
    """Does a node path turn where an OSM turn restriction forbids it: from way A through node n onto way
    B where a no_* restriction names (A, n, B), or onto any way but the one an only_* restriction names?"""
    ids = [index.ways[g.edges[u, v]["way"]].id for u, v in zip(path[:-1], path[1:])]
    for k in range(1, len(ids)):
        a, n, b = ids[k - 1], path[k], ids[k]
        if (a, n, b) in banned or ((a, n) in only and only[(a, n)] != b):
            return True
    return False


def random_routes(
    roadmap: RoadMap,
    count: int,
    length_m: float,
    seed: int,
    spacing_m: float = 10.0,
    *,
    z_of=_flat,
    index: WayIndex | None = None,
    graph: nx.Graph | None = None,
    accept=None,
) -> list[Route]:
    """`count` open routes of about length_m (less START_IN_M, and DEAD_END_TRIM_M where one starts at
    a dead end), drawn from `seed`; accept: (Route, least clearance [m]) -> bool, the route check.

    Too few found after MAX_TRIES_PER_ROUTE draws per route is a ScenarioError saying how many were found.
    """
    index = index or WayIndex(roadmap)
    g = graph or road_graph(index)
    dg = strongly_connected_core(g)
    nodes = sorted(dg.nodes)
    if len(nodes) < 2:
        raise ScenarioError(
            "no two places on the map are joined both ways by roads", file=roadmap.source, key="route.random"
        )
    rng = np.random.default_rng(seed)
    banned = {(f, v, to) for kind, f, v, to in roadmap.restrictions if kind.startswith("no_")}
    only = {(f, v): to for kind, f, v, to in roadmap.restrictions if kind.startswith("only_")}
    out: list[Route] = []
    tries, rejected = 0, {"length": 0, "turn": 0, "restriction": 0, "check": 0}
    while len(out) < count and tries < MAX_TRIES_PER_ROUTE * count:
        tries += 1
        origin = nodes[int(rng.integers(len(nodes)))]
        dist, paths = nx.single_source_dijkstra(dg, origin, cutoff=length_m, weight="length")
        # the route ends length_m along its drive: inside an edge leaving a node reached sooner
        ends = [
            (u, v)
            for u in sorted(dist)
            for v in sorted(dg.successors(u))
            if dist[u] < length_m <= dist[u] + dg.edges[u, v]["length"] and (len(paths[u]) < 2 or v != paths[u][-2])
        ]
        if not ends:
            rejected["length"] += 1
            continue
        u, v = ends[int(rng.integers(len(ends)))]
        points = _path_points(index, g, paths[u], z_of) if len(paths[u]) > 1 else np.zeros((0, 3))
        e = g.edges[u, v]
        s_u, s_v = e["s"][u], e["s"][v]
        s_end = s_u + (length_m - dist[u]) * (1.0 if s_v >= s_u else -1.0)
        s = np.linspace(s_u, s_end, max(2, int(np.ceil(abs(s_end - s_u) / 5.0)) + 1))
        tail = np.hstack([index.point_at(e["way"], s), np.asarray(z_of(e["way"], s))[:, None]])
        points = np.vstack([points, tail[1:] if len(points) else tail])
        path = drop_spurs(paths[u] + [v], False)
        if path != paths[u] + [v]:
            rejected["turn"] += 1  # turned back on itself
            continue
        if (banned or only) and breaks_restriction(path, g, index, banned, only):
            rejected["restriction"] += 1
            continue
        line = round_corners(_start_in(trim_dead_ends(points, g, paths[u][:1] + [None])))  # drivable arcs
        wp = resample_curved(line, spacing_m)
        rt = Route(wp, False, float(np.linalg.norm(np.diff(wp[:, :2], axis=0), axis=1).sum()))
        if max_turn_deg(rt.waypoints, False) > MAX_TURN_DEG:
            rejected["turn"] += 1
            continue
        if accept is not None and not accept(rt, RANDOM_CLEARANCE_M):
            rejected["check"] += 1
            continue
        out.append(rt)
    if len(out) < count:
        why = ", ".join(f"{n} {k}" for k, n in rejected.items() if n)
        raise ScenarioError(
            f"found only {len(out)} of {count} drivable routes of {length_m:.0f} m in "
            f"{tries} draws (rejected: {why}); ask for fewer or shorter routes",
            file=roadmap.source,
            key="route.random",
        )
    return out


__all__ = ["random_routes", "route_spawn", "strongly_connected_core", "RANDOM_COUNT_RANGE", "RANDOM_LENGTH_RANGE_M"]
