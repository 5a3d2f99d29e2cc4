"""A `RoadMap` -> a 2.5D `Scenario`: levels, ramps, stacked road surfaces, walls, route and spawn.

Recipe: (1) each way's level is its `layer`; ways that cross in the plane without a shared node
where one is a motorway, trunk or *_link are lifted apart (untagged grade separation); (2) each
way gets a height profile along its arc length, ramping where it meets ways of another level at
shared nodes; (3) per level, the buffered ways are unioned and cleaned into an area (`level_area`,
in tiles on a large map) whose boundary becomes walls (z range about the local road height) and
whose interior becomes surface triangles; (4) wall pieces of one level lying inside another
level's area at about the same height (a ramp's foot on its street) are dropped so cars drive
across the joint; (5) one-way ways become the way pieces of the one-way rule (`oneway`). Route and
spawn come from `routing` and `explore`, keeping to one-way directions; a given spawn heading
against one is an error. Imports numpy, shapely, `errors` and `scenario.{core, mesh, level_area,
oneway, roads, routing, explore, random_routes, route_check, speed_limits}`; no Taichi.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, replace

import numpy as np
import shapely

from ..errors import ScenarioError
from .core import DEFAULT_CELL_M, Scenario
from .mesh import WALL_ABOVE_M, WALL_BELOW_M, _polygons, triangulate_area
from .level_area import buffer_ways, clean_area
from .roads import RoadMap
from .explore import auto_spawn, explore_route
from .oneway import piece_under, way_pieces, wrong_way
from .speed_limits import route_limits
from .route_check import RouteCheck, check_route
from .random_routes import random_routes, route_spawn
from .routing import WayIndex, road_graph, route_via, snap_spawn

CREDITS = "© OpenStreetMap contributors"
LAYER_HEIGHT_M = 6.0  # height of one level [m]
RAMP_M = 80.0  # length over which a way climbs from a shared node to its level [m]
RAMP_CLEARANCE_M = 3.0  # a ramp reaches its level this far before the kerb of a road it crosses [m]
WALL_PIECE_M = 5.0  # longest wall segment, so each piece's z range follows the road [m]
JOINT_DZ_M = 1.5  # boundary pieces inside another level's area within this height are a joint [m]
SURFACE_CELL_M = 5.0  # sloped levels are cut into cells this size before triangulation [m]
CELL_MARGIN_M = 2.0  # a level's area reaches at most this far beyond its ways' half widths [m]
SEARCH_CELL_M = 64.0  # cells of the coarse grid that tells which points may be near a sloped way [m]
PROFILE_STEP_M = 5.0  # height profiles are sampled at least this often [m]
MAX_LIFT_ROUNDS = 8


def motorway_rank(highway: str) -> int | None:
    """Grade-separation priority of a class (0 the highest), None for ordinary streets."""
    order = ("motorway", "trunk", "motorway_link", "trunk_link")
    if highway in order:
        return order.index(highway)
    return len(order) if highway.endswith("_link") else None


@dataclass(frozen=True)
class Levels:
    """Per way: its level, whether untagged grade separation lifted it, and its plane crossings."""

    level: np.ndarray  # (n_ways,) i64 level (0 ground, 1 one deck up, -1 tunnel)
    lifted: np.ndarray  # (n_ways,) bool: raised because it crossed another way without a node
    crossings: list  # per way: [(s along this way [m], other way index)] where they cross unjoined


def crossings_without_node(index: WayIndex, tol_m: float = 0.05) -> list[tuple[int, int, float, float]]:
    """(way a, way b, s on a, s on b) for every point where two ways cross without a shared node."""
    lines = np.array(index.lines, dtype=object)
    a_idx, b_idx = index.tree.query(lines, predicate="intersects")
    out = []
    for a, b in zip(a_idx.tolist(), b_idx.tolist()):
        if a >= b:
            continue
        wa, wb = index.ways[a], index.ways[b]
        shared = np.intersect1d(wa.node_ids, wb.node_ids)
        shared_xy = wa.xy[np.isin(wa.node_ids, shared)]
        hit = index.lines[a].intersection(index.lines[b])
        for p in shapely.get_parts(hit):
            if p.geom_type != "Point":
                continue  # collinear overlap: drawn twice, not a crossing
            xy = np.asarray(p.coords[0])
            if len(shared_xy) and np.min(np.linalg.norm(shared_xy - xy, axis=1)) < tol_m:
                continue
            out.append((a, b, float(index.lines[a].project(p)), float(index.lines[b].project(p))))
    return out


def way_levels(index: WayIndex, crossings=None) -> Levels:
    """Levels from `layer`, then untagged grade separation: of two ways at one level that cross
    without a node, the motorway-class one (the higher class; tie: the larger id) goes one up."""
    ways = index.ways
    level = np.array([int(w.layer) for w in ways], dtype=np.int64)
    lifted = np.zeros(len(ways), dtype=bool)
    crossings = crossings_without_node(index) if crossings is None else crossings
    for _ in range(MAX_LIFT_ROUNDS):
        changed = False
        for a, b, _, _ in crossings:
            if level[a] != level[b]:
                continue
            ra, rb = motorway_rank(ways[a].highway), motorway_rank(ways[b].highway)
            if ra is None and rb is None:
                continue  # two streets crossing unjoined at one level: leave them merged
            ka = (ra if ra is not None else 99, -ways[a].id)
            kb = (rb if rb is not None else 99, -ways[b].id)
            up = a if ka < kb else b
            level[up] += 1
            lifted[up] = True
            changed = True
        if not changed:
            break
    per_way: list[list] = [[] for _ in ways]
    for a, b, sa, sb in crossings:
        per_way[a].append((sa, b))
        per_way[b].append((sb, a))
    return Levels(level, lifted, per_way)


class WayHeights:
    """Each way's height along its arc length: its level, ramping at shared nodes to other levels."""

    def __init__(
        self,
        index: WayIndex,
        levels: Levels,
        layer_height_m: float = LAYER_HEIGHT_M,
        ramp_m: float = RAMP_M,
        passes: int = 3,
    ):
        self.index, self.levels, self.ramp_m = index, levels, ramp_m
        self.base = [float(lv) * layer_height_m for lv in levels.level]
        self.s = [np.array([0.0, s[-1]]) for s in index.s_nodes]
        self.z = [np.array([h, h]) for h in self.base]
        anchors = self._anchors(index, levels)
        # a ramp ends at the height its base way really has at the node, which may itself be on a
        # ramp: a few passes settle chains (link -> ramped motorway -> street)
        for _ in range(passes):
            zs = [[(s_a, float(self(b, [s_b])[0])) for s_a, b, s_b in items] for items in anchors]
            for w in range(len(anchors)):
                self.s[w], self.z[w] = self._profile(w, zs[w])

    def _profile(self, w: int, anchors) -> tuple[np.ndarray, np.ndarray]:
        h, lv, index = self.base[w], self.levels.level, self.index
        s_nodes = index.s_nodes[w]
        length = float(s_nodes[-1])
        if not anchors:
            return np.array([0.0, length]), np.array([h, h])
        ramps = []
        for s_a, z_a in anchors:
            r = min(self.ramp_m, length)
            others = [abs(s_b - s_a) for s_b, _ in anchors if abs(s_b - s_a) > 1e-6]
            if others:
                r = min(r, 0.5 * min(others))
            for s_c, o in self.levels.crossings[w]:
                if lv[o] != lv[w]:
                    d = abs(s_c - s_a)
                    r = min(r, max(d - 0.5 * index.ways[o].width_m - RAMP_CLEARANCE_M, 0.5 * d))
            ramps.append((s_a, z_a, max(r, 1e-3)))
        s = np.unique(
            np.concatenate(
                [
                    s_nodes,
                    np.linspace(0.0, length, max(2, int(np.ceil(length / PROFILE_STEP_M)) + 1)),
                    np.clip([q for s_a, _, r in ramps for q in (s_a - r, s_a + r)], 0.0, length),
                ]
            )
        )
        dev = np.zeros_like(s)
        for s_a, z_a, r in ramps:
            d = (z_a - h) * (1.0 - np.minimum(np.abs(s - s_a) / r, 1.0))
            dev = np.where(np.abs(d) > np.abs(dev), d, dev)
        return s, h + dev

    @staticmethod
    def _anchors(index: WayIndex, levels: Levels) -> list[list]:
        """Per way: (s here, base way, s on the base way) of shared nodes whose level differs.

        A node's level is that of the ways passing through it (the node is interior to them), else
        of all its ways; of several, the one nearest the ground. Ways of other levels ramp to it.
        """
        at_node: dict[int, list] = {}
        for w, way in enumerate(index.ways):
            n = len(way.node_ids)
            for k, nid in enumerate(way.node_ids.tolist()):
                at_node.setdefault(nid, []).append((w, k, 0 < k < n - 1))
        anchors: list[list] = [[] for _ in index.ways]
        for items in at_node.values():
            lv = {int(levels.level[w]) for w, _, _ in items}
            if len(lv) < 2:
                continue
            through = [int(levels.level[w]) for w, _, inner in items if inner]
            base = min(through or lv, key=lambda v: (abs(v), v))
            bw, bk = next((w, k) for w, k, inner in items if int(levels.level[w]) == base and (inner or not through))
            for w, k, _ in items:
                if int(levels.level[w]) != base:
                    anchors[w].append((float(index.s_nodes[w][k]), bw, float(index.s_nodes[bw][bk])))
        return anchors

    def __call__(self, w: int, s) -> np.ndarray:
        return np.interp(np.atleast_1d(np.asarray(s, dtype=np.float64)), self.s[w], self.z[w])

    def is_flat(self, w: int) -> bool:
        return bool(np.ptp(self.z[w]) == 0.0)


class LevelSurface:
    """One level's ways: road height at any point from the nearest of them."""

    def __init__(self, index: WayIndex, heights: WayHeights, ways: np.ndarray):
        self.ways = np.asarray(ways, dtype=np.int64)
        self.lines = np.array([index.lines[w] for w in self.ways], dtype=object)
        self.half_m = np.array([0.5 * index.ways[w].width_m for w in self.ways])  # (n,) f64 [m]
        self.reach_m = float(self.half_m.max()) + CELL_MARGIN_M  # the nearest way lies within this [m]
        self.tree = shapely.STRtree(self.lines)
        self.heights = heights
        # a point farther than reach from every sloped way is nearest a flat one: the level's height
        # without a search (most of a city's walls, 12 of a 3,000 km build's 15 s of heights)
        flat = np.array([heights.is_flat(int(w)) for w in self.ways])
        flat_z = {float(heights(int(w), [0.0])[0]) for w in self.ways[flat]}
        self.flat_z = flat_z.pop() if len(flat_z) == 1 else None  # else every point searches
        self._sloped_cells = _cells_near(self.lines[~flat], self.reach_m) if self.flat_z is not None else None

    def z_at(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if len(xy) == 0:
            return np.zeros(0)
        # wall pieces share their ends: each distinct point once (as complex numbers, a third of the
        # time of np.unique(axis=0))
        xy = np.ascontiguousarray(xy)
        distinct, back = np.unique(xy.view(np.complex128).ravel(), return_inverse=True)
        xy = np.stack([distinct.real, distinct.imag], axis=1)
        z = np.empty(len(xy))
        search = self._searched(xy)
        z[~search] = self.flat_z
        z[search] = self._nearest_way_z(xy[search])
        return z[back.ravel()]

    def _searched(self, xy: np.ndarray) -> np.ndarray:
        """(n,) bool: the points that may lie within reach of a sloped way, so need the search."""
        if self.flat_z is None:
            return np.ones(len(xy), dtype=bool)
        return np.isin(_cell_keys(xy), self._sloped_cells)

    def _nearest_way_z(self, xy: np.ndarray) -> np.ndarray:
        if len(xy) == 0:
            return np.zeros(0)
        pts = shapely.points(xy)
        # every point asked about lies on this level's road: the ways within reach, their distances in
        # one vectorised call and the nearest per point (ties: the lowest index) took a third of the
        # time of STRtree.query_nearest (1.9 s for 100,000 points on 1,000 km of road, shapely 2.2);
        # a point beyond reach (none seen) falls back to query_nearest
        near = self.tree.query(pts, predicate="dwithin", distance=self.reach_m)
        dist = shapely.distance(self.lines[near[1]], pts[near[0]])
        order = np.lexsort((near[1], dist, near[0]))
        found, first = np.unique(near[0][order], return_index=True)
        way_of = np.full(len(xy), -1, dtype=np.int64)
        way_of[found] = near[1][order][first]
        far = np.flatnonzero(way_of < 0)
        if len(far):
            near = self.tree.query_nearest(pts[far], all_matches=False)
            way_of[far[near[0]]] = near[1]
        s = shapely.line_locate_point(self.lines[way_of], pts)
        z = np.empty(len(xy))
        # points grouped by way with one sort: a mask per way made this quadratic (13 s of a 1,000 km build)
        order = np.argsort(way_of, kind="stable")
        ks, first = np.unique(way_of[order], return_index=True)
        for k, a, b in zip(ks.tolist(), first.tolist(), [*first[1:].tolist(), len(order)]):
            m = order[a:b]
            z[m] = self.heights(int(self.ways[k]), s[m])
        return z

    def cells(self, origin: tuple[float, float], cell_m: float, shape: tuple[int, int]) -> np.ndarray:
        """Sorted ids iy * nx + ix of the cells of a grid (lower-left corner origin, shape (ny, nx)) that
        may meet this level's road: those within half a width (plus a margin for the area's cleaning)
        of a centre-line, found per piece of centre-line at most one cell long."""
        ny, nx = shape
        lines = shapely.segmentize(self.lines, cell_m)
        coords, line_of = shapely.get_coordinates(lines, return_index=True)
        same = line_of[1:] == line_of[:-1]  # consecutive points of one line: a segment
        a, b = coords[:-1][same], coords[1:][same]
        reach = self.half_m[line_of[:-1][same]] + CELL_MARGIN_M
        lo = np.floor((np.minimum(a, b) - reach[:, None] - origin) / cell_m).astype(np.int64)
        hi = np.floor((np.maximum(a, b) + reach[:, None] - origin) / cell_m).astype(np.int64)
        lo = np.clip(lo, 0, [nx - 1, ny - 1])
        hi = np.clip(hi, 0, [nx - 1, ny - 1])
        span = hi - lo + 1
        n = span[:, 0] * span[:, 1]
        seg = np.repeat(np.arange(len(n)), n)
        k = np.arange(len(seg)) - np.repeat(np.cumsum(n) - n, n)  # rank within a segment's block
        ix = lo[seg, 0] + k % span[seg, 0]
        iy = lo[seg, 1] + k // span[seg, 0]
        return np.unique(iy * nx + ix)


def _edges(lines) -> np.ndarray:
    """(n, 4) x0, y0, x1, y1 of every segment of a (multi)line geometry."""
    rows = [np.zeros((0, 4))]
    for part in shapely.get_parts(lines):
        if part.geom_type in ("LineString", "LinearRing") and not part.is_empty:
            xy = np.asarray(part.coords)[:, :2]
            rows.append(np.hstack([xy[:-1], xy[1:]]))
    seg = np.vstack(rows)
    return seg[np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1]) > 1e-9]


def _cell_keys(xy: np.ndarray) -> np.ndarray:
    """One int64 key per point: its cell of the SEARCH_CELL_M grid anchored at the origin."""
    c = np.floor(np.asarray(xy) / SEARCH_CELL_M).astype(np.int64)
    return (c[:, 0] << 32) + c[:, 1]


def _cells_near(lines: np.ndarray, reach_m: float) -> np.ndarray:
    """Sorted keys of every SEARCH_CELL_M cell that a line's bounding box, grown by reach_m, meets."""
    if len(lines) == 0:
        return np.zeros(0, dtype=np.int64)
    b = shapely.bounds(lines)
    lo = np.floor((b[:, :2] - reach_m) / SEARCH_CELL_M).astype(np.int64)
    span = np.floor((b[:, 2:] + reach_m) / SEARCH_CELL_M).astype(np.int64) - lo + 1
    n = span[:, 0] * span[:, 1]
    box = np.repeat(np.arange(len(n)), n)
    k = np.arange(len(box)) - np.repeat(np.cumsum(n) - n, n)  # rank within a box's block of cells
    cx, cy = lo[box, 0] + k % span[box, 0], lo[box, 1] + k // span[box, 0]
    return np.unique((cx << 32) + cy)


def level_walls(areas: dict, surfaces: dict) -> np.ndarray:
    """(n, 6) walls of every level: its area's boundary in pieces <= WALL_PIECE_M, z range about the
    local road height; pieces inside another level's area within JOINT_DZ_M of its height dropped."""
    out = [np.zeros((0, 6))]
    for lv, area in areas.items():
        others = [a for o, a in areas.items() if o != lv]
        bnd = area.boundary  # rings oriented road-on-the-left by clean_area
        if others:
            other = shapely.union_all(others)
            kept = _edges(shapely.segmentize(bnd.difference(other), WALL_PIECE_M))
            inner = _edges(shapely.segmentize(bnd.intersection(other), WALL_PIECE_M))
            mid = 0.5 * (inner[:, :2] + inner[:, 2:])
            z_here = surfaces[lv].z_at(mid)
            joint = np.zeros(len(inner), dtype=bool)
            for o, a in areas.items():
                if o == lv:
                    continue
                # within 1e-6 m of the area: its 1e-6 m buffer, which took a fifth of the buffering
                cover = shapely.dwithin(a, shapely.points(mid), 1e-6)
                if cover.any():
                    dz = np.abs(surfaces[o].z_at(mid[cover]) - z_here[cover])
                    joint[np.flatnonzero(cover)[dz < JOINT_DZ_M]] = True
            seg = np.vstack([kept, inner[~joint]])
        else:
            seg = _edges(shapely.segmentize(bnd, WALL_PIECE_M))
        z0, z1 = surfaces[lv].z_at(np.vstack([seg[:, :2], seg[:, 2:]])).reshape(2, -1)  # ends shared: one ask
        z = np.stack([np.minimum(z0, z1) - WALL_BELOW_M, np.maximum(z0, z1) + WALL_ABOVE_M], 1)
        out.append(np.hstack([seg, z]))
    return np.vstack(out)


def level_surface(
    area, surface: LevelSurface, flat_z: float | None, cell_m: float = SURFACE_CELL_M
) -> tuple[np.ndarray, np.ndarray]:
    """Triangles of one level: a flat level in one earcut pass; a sloped one cut into cells first so
    no triangle spans a ramp's kink, with vertex heights from the nearest way of the level."""
    if flat_z is not None:
        return triangulate_area(area, flat_z)
    x0, y0, x1, y1 = area.bounds
    xs = np.arange(np.floor(x0 / cell_m) * cell_m, x1, cell_m)
    ys = np.arange(np.floor(y0 / cell_m) * cell_m, y1, cell_m)
    # only cells near the level's ways, in the bounding box's row-major order: the whole box made
    # 4 M cells for a 10 x 10 km map, 13 GB for a 30 x 35 km one
    ids = surface.cells((xs[0], ys[0]), cell_m, (len(ys), len(xs)))
    gx, gy = xs[ids % len(xs)], ys[ids // len(xs)]
    boxes = shapely.box(gx, gy, gx + cell_m, gy + cell_m)
    shapely.prepare(area)
    boxes = boxes[shapely.intersects(area, boxes)]
    pieces = [p for g in shapely.intersection(boxes, area) for p in _polygons(g) if p.area > 1e-6]
    verts, faces, offset = [], [], 0
    for piece in pieces:
        v, f = triangulate_area(piece, 0.0)
        verts.append(v)
        faces.append(f + offset)
        offset += len(v)
    v = np.vstack(verts)
    v[:, 2] = surface.z_at(v[:, :2])
    return v, np.vstack(faces).astype(np.int32)


def build_city(
    roadmap: RoadMap,
    *,
    name: str,
    route=("explore",),
    spawn=("auto",),
    spacing_m: float = 10.0,
    layer_height_m: float = LAYER_HEIGHT_M,
    ramp_m: float = RAMP_M,
    metadata: dict | None = None,
    cell_m: float = DEFAULT_CELL_M,
) -> Scenario:
    """The 2.5D scenario of a road map.

    route: ("via", [(x, y), ...]) in the map's metric frame (closed when the last equals the first)
    or ("explore",) or ("explore", length_m). spawn: ("auto",) or (x, y, heading_rad). An explored
    route that is not the loop asked for says why in metadata["route_note"].
    """
    t0 = time.perf_counter()
    ways = [w for w in roadmap.ways if len(w.xy) >= 2 and np.linalg.norm(np.diff(w.xy, axis=0), axis=1).sum() > 0]
    if not ways:
        raise ScenarioError("no drivable ways in the map", file=roadmap.source)
    roadmap = RoadMap(
        roadmap.source,
        roadmap.origin_lat,
        roadmap.origin_lon,
        ways,
        roadmap.buildings,
        roadmap.bounds_latlon,
        roadmap.restrictions,
    )
    index = WayIndex(roadmap)
    levels = way_levels(index)
    heights = WayHeights(index, levels, layer_height_m, ramp_m)

    areas, surfaces, verts, faces, offset = {}, {}, [], [], 0
    for lv in sorted(set(levels.level.tolist())):
        members = np.flatnonzero(levels.level == lv)
        areas[lv] = clean_area(buffer_ways(index, members))
        surfaces[lv] = LevelSurface(index, heights, members)
        flat = all(heights.is_flat(w) for w in members)
        v, f = level_surface(areas[lv], surfaces[lv], lv * layer_height_m if flat else None)
        verts.append(v)
        faces.append(f + offset)
        offset += len(v)
    walls = level_walls(areas, surfaces)
    pieces, piece_way = way_pieces(index, levels.level, levels.crossings, heights)

    graph = road_graph(index)
    checker = RouteChecker(walls, np.vstack(verts), np.vstack(faces).astype(np.int32), index, cell_m)
    kind = route[0] if route else None
    if kind == "via":
        rt = route_via(roadmap, route[1], spacing_m, z_of=heights, index=index, graph=graph)
        failures = checker(rt).failures
        if failures:
            more = f" (and {len(failures) - 1} more)" if len(failures) > 1 else ""
            raise ScenarioError(
                f"the route is not drivable: {failures[0].describe()}{more}", file=roadmap.source, key="route"
            )
    elif kind == "random":
        count, length_m, seed = route[1], route[2], route[3]
        routes = random_routes(
            roadmap,
            count,
            length_m,
            seed,
            spacing_m,
            z_of=heights,
            index=index,
            graph=graph,
            accept=lambda r, clear_m: _random_ok(checker(r, route_spawn(r)), clear_m),
        )
        rt = routes[0]
    elif kind == "explore":
        rt = explore_route(
            roadmap,
            spacing_m,
            z_of=heights,
            index=index,
            graph=graph,
            accept=lambda r: checker(r).ok,
            **({"length_m": float(route[1])} if len(route) > 1 else {}),
        )
    else:
        raise ScenarioError(
            f"route must be ('via', points), ('explore',) or ('random', count, length_m, seed), not {route!r}",
            file=roadmap.source,
            key="route",
        )
    if kind != "random":
        routes = [rt]
    if kind == "random":  # each route starts at its own start
        spawns = route_spawn(rt)[None, :]
    elif spawn and spawn[0] == "auto":
        spawns = auto_spawn(roadmap, route=rt, z_of=heights, index=index)
    elif spawn and len(spawn) == 3:
        spawns = snap_spawn(roadmap, float(spawn[0]), float(spawn[1]), float(spawn[2]), z_of=heights, index=index)
    else:
        raise ScenarioError(
            f"spawn must be ('auto',) or (x, y, heading_rad), not {spawn!r}", file=roadmap.source, key="spawn"
        )
    for x, y, z, heading in spawns:
        if wrong_way(pieces, x, y, z, heading):
            w = int(piece_way[piece_under(pieces, x, y, z)])
            raise ScenarioError(
                f"spawn at ({x:.1f}, {y:.1f}) m heads against the one-way direction of "
                f"'{index.name(w)}' (way {ways[w].id})",
                file=roadmap.source,
                key="spawn",
            )
    check = checker(rt, spawns[0])
    if not check.ok:  # explore found no candidate that passes (or a given spawn is tight): `scenario check` exits 1
        rt = replace(
            rt,
            note=(rt.note + "; " if rt.note else "")
            + "fails the route check: "
            + "; ".join(f.describe() for f in check.failures[:3]),
        )

    meta = dict(metadata or {})
    meta.setdefault("source", roadmap.source)
    meta.setdefault("credits", CREDITS)
    meta.update(
        origin_lat=roadmap.origin_lat,
        origin_lon=roadmap.origin_lon,
        road_km=float(sum(index.s_nodes[w][-1] for w in range(len(ways))) / 1000.0),
        n_ways=len(ways),
        width_rules=dict(Counter(w.width_rule for w in ways)),
        levels={str(k): int(v) for k, v in Counter(levels.level.tolist()).items()},
        n_lifted=int(levels.lifted.sum()),
        n_oneway_ways=int(sum(w.oneway for w in ways)),
        area_m2=float(shapely.union_all(list(areas.values())).area),
        layer_height_m=layer_height_m,
        build_s=round(time.perf_counter() - t0, 3),
    )
    if rt.note:
        meta["route_note"] = rt.note
    meta["route_check"] = check_summary(check)
    if kind == "random":
        meta["routes"] = {
            "count": len(routes),
            "length_m": [round(r.length_m, 1) for r in routes],
            "seed": int(route[3]),
        }
    limits = tuple(route_limits(index, heights, r.waypoints, r.closed) for r in [rt, *routes[1:]])
    meta["speed_rules"] = dict(Counter("maxspeed" if w.maxspeed_mps is not None else "class_default" for w in ways))
    return Scenario(
        name=name,
        walls=walls,
        vertices=np.vstack(verts),
        faces=np.vstack(faces).astype(np.int32),
        route=rt.waypoints,
        route_closed=rt.closed,
        spawns=spawns,
        metadata=meta,
        cell_m=cell_m,
        way_pieces=pieces,
        more_routes=tuple((r.waypoints, r.closed, route_spawn(r)) for r in routes[1:]),
        route_limits=limits,
    )


class RouteChecker:
    """`route_check.check_route` of candidate routes over one map's walls and surface, naming the street
    of each failure: explore skips the candidates it fails, a via route that fails is an error."""

    def __init__(self, walls, vertices, faces, index: WayIndex, cell_m: float):
        # the route is a placeholder: the checks read the map and the candidate route only
        self.map = Scenario(
            name="check",
            walls=walls,
            vertices=vertices,
            faces=faces,
            route=vertices[:2].copy(),
            route_closed=False,
            spawns=np.zeros((1, 4)),
            cell_m=cell_m,
        )
        self.index = index

    def street_of(self, xy) -> str:
        return self.index.name(self.index.nearest(xy)[0])

    def __call__(self, rt, spawn=None) -> RouteCheck:
        return check_route(self.map, rt.waypoints, rt.closed, street_of=self.street_of, spawn=spawn)


def _random_ok(check: RouteCheck, clear_m: float) -> bool:
    return check.ok and check.min_clearance_m >= clear_m


def check_summary(check: RouteCheck) -> dict:
    """The route check as scenario metadata: each check's worst value and the failures, described."""
    return {
        "ok": check.ok,
        "min_clearance_m": round(check.min_clearance_m, 3) if np.isfinite(check.min_clearance_m) else None,
        "max_grade_pct": round(100 * check.max_grade, 2),
        "max_level_gap_m": round(check.max_level_gap_m, 3) if np.isfinite(check.max_level_gap_m) else None,
        "max_turn_deg": round(check.max_turn_deg, 1),
        "failures": [f.describe() for f in check.failures],
    }


def city_parts(roadmap: RoadMap, layer_height_m: float = LAYER_HEIGHT_M, ramp_m: float = RAMP_M):
    """(index, levels, heights, {level: (clean area, raw union)}): the intermediate geometry, for
    checks and drawings that compare the scenario against its ways."""
    index = WayIndex(roadmap)
    levels = way_levels(index)
    heights = WayHeights(index, levels, layer_height_m, ramp_m)
    areas = {}
    for lv in sorted(set(levels.level.tolist())):
        polys = buffer_ways(index, np.flatnonzero(levels.level == lv))
        areas[lv] = (clean_area(polys), shapely.union_all(polys))
    return index, levels, heights, areas


__all__ = [
    "build_city",
    "city_parts",
    "way_levels",
    "crossings_without_node",
    "WayHeights",
    "LevelSurface",
    "buffer_ways",
    "clean_area",
    "level_walls",
    "level_surface",
    "motorway_rank",
    "Levels",
    "CREDITS",
]
