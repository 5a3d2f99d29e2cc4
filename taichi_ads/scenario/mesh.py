"""Road centre-lines -> the pieces of a `Scenario`: drivable area, walls, surface, route, spawns.

Every builder (the built-in town, the OSM importer) goes through these small functions so that the
geometry rules live in one place: roads are buffered by half their width, unioned and cleaned into
the drivable area; its boundary rings become walls; its interior is triangulated into the surface.
Imports numpy, shapely, trimesh and `scenario.core`; no Taichi.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from shapely.geometry import LineString, MultiPolygon, Point, Polygon
from shapely.geometry.polygon import orient
from shapely.ops import unary_union
from trimesh.creation import triangulate_polygon

from .core import DEFAULT_CELL_M, Scenario

CLEAN_M = 0.05  # closing radius that seals hairline gaps and zero-width notches [m]
SIMPLIFY_M = 0.02  # boundary simplification tolerance [m]
MIN_HOLE_M2 = 1.0  # holes smaller than this are union artefacts, not blocks [m^2]
WALL_BELOW_M = 1.0  # walls reach this far below the road [m]
WALL_ABOVE_M = 4.0  # ... and this far above it [m]


@dataclass(frozen=True)
class Road:
    """One road: a centre-line polyline with a width, at one height."""

    name: str
    points: np.ndarray  # (n, 2) f64 centre-line x, y [m]
    width_m: float  # kerb to kerb [m]
    z_m: float = 0.0  # road height [m]

    def line(self) -> LineString:
        return LineString(np.asarray(self.points, dtype=np.float64)[:, :2])


@dataclass(frozen=True)
class RoadGraph:
    """Junctions and dead ends: nodes where centre-lines end or meet, edges the pieces between."""

    nodes: np.ndarray  # (n_nodes, 2) f64 x, y [m]
    edges: list = field(default_factory=list)  # (node_a, node_b, road name) per road piece

    @property
    def degree(self) -> np.ndarray:
        deg = np.zeros(len(self.nodes), dtype=np.int64)
        for a, b, _ in self.edges:
            deg[a] += 1
            deg[b] += 1
        return deg


# ------------------------------------------------------------------ polylines


def arc_points(center, radius_m: float, start_deg: float, end_deg: float, max_sagitta_m: float = 0.05) -> np.ndarray:
    """(n, 2) points along a circular arc, counter-clockwise when end_deg > start_deg.

    The step keeps every chord within `max_sagitta_m` of the true circle, so walls stay smooth.
    """
    a0, a1 = np.radians(start_deg), np.radians(end_deg)
    step = 2.0 * np.arccos(max(1.0 - max_sagitta_m / radius_m, -1.0))
    n = max(2, int(np.ceil(abs(a1 - a0) / step)) + 1)
    a = np.linspace(a0, a1, n)
    return np.stack([center[0] + radius_m * np.cos(a), center[1] + radius_m * np.sin(a)], axis=1)


def fillet_corner(prev_pt, corner, next_pt, radius_m: float) -> tuple[np.ndarray, float]:
    """Points of the arc of `radius_m` that rounds `corner`, and its tangent length [m].

    A straight (or reversed) corner returns just the corner and tangent length 0.
    """
    p = np.asarray(corner, dtype=np.float64)
    u1 = p - np.asarray(prev_pt, dtype=np.float64)
    u2 = np.asarray(next_pt, dtype=np.float64) - p
    u1 /= np.linalg.norm(u1)
    u2 /= np.linalg.norm(u2)
    turn = np.arctan2(u1[0] * u2[1] - u1[1] * u2[0], float(u1 @ u2))  # signed, + = left
    if abs(turn) < 1e-6 or abs(turn) > np.pi - 1e-3:
        return p[None, :], 0.0
    t = radius_m * np.tan(abs(turn) / 2.0)
    t1 = p - u1 * t
    left = np.array([-u1[1], u1[0]])
    centre = t1 + left * radius_m * np.sign(turn)
    a0 = np.degrees(np.arctan2(t1[1] - centre[1], t1[0] - centre[0]))
    return arc_points(centre, radius_m, a0, a0 + np.degrees(turn)), float(t)


def polyline_length(points: np.ndarray, closed: bool = False) -> float:
    pts = np.asarray(points, dtype=np.float64)[:, :2]
    if closed:
        pts = np.vstack([pts, pts[:1]])
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def resample_route(points, spacing_m: float = 10.0, closed: bool = False) -> np.ndarray:
    """(n, 3) waypoints evenly spaced along a polyline, about `spacing_m` apart.

    The spacing is stretched so the waypoints divide the length exactly: a loop then closes with
    the same gap as every other, and an open route ends on its last point. z is interpolated
    (0 where the points are 2-D).
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.shape[1] == 2:
        pts = np.hstack([pts, np.zeros((len(pts), 1))])
    if closed:
        if np.linalg.norm(pts[0, :2] - pts[-1, :2]) < 1e-9:
            pts = pts[:-1]
        pts = np.vstack([pts, pts[:1]])
    seg = np.linalg.norm(np.diff(pts[:, :2], axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-9])  # drop repeated points
    pts, s = pts[keep], np.concatenate([[0.0], np.cumsum(seg[seg > 1e-9])])
    n = max(1, int(round(s[-1] / spacing_m)))
    targets = np.linspace(0.0, s[-1], n + 1)
    if closed:
        targets = targets[:-1]
    return np.stack([np.interp(targets, s, pts[:, k]) for k in range(3)], axis=1)


def spawn_from_route(route: np.ndarray) -> np.ndarray:
    """(1, 4) spawn pose at the first waypoint, heading along the first route segment."""
    d = route[1, :2] - route[0, :2]
    return np.array([[route[0, 0], route[0, 1], route[0, 2], np.arctan2(d[1], d[0])]])


# ------------------------------------------------------------------ area, walls, surface


def buffer_road(road: Road, quad_segs: int = 8) -> Polygon:
    """The road's footprint: flat caps at its ends, round joins so curves stay smooth."""
    return road.line().buffer(road.width_m / 2.0, cap_style="flat", join_style="round", quad_segs=quad_segs)


def _polygons(geom) -> list[Polygon]:
    if isinstance(geom, Polygon):
        return [] if geom.is_empty else [geom]
    if isinstance(geom, MultiPolygon):
        return [g for g in geom.geoms if not g.is_empty]
    return [g for part in getattr(geom, "geoms", []) for g in _polygons(part)]


def drivable_area(roads, clean_m: float = CLEAN_M, simplify_m: float = SIMPLIFY_M, min_hole_m2: float = MIN_HOLE_M2):
    """The union of the buffered roads, cleaned so no car can catch on a union artefact.

    A closing (grow then shrink by `clean_m`) seals hairline gaps between pieces and zero-width
    notches where kerbs meet at a shallow angle; tiny holes are dropped and the boundary is
    simplified. Rings are oriented so the road lies left of every exterior and hole edge.
    """
    union = unary_union([buffer_road(r) for r in roads])
    closed = union.buffer(clean_m, join_style="mitre").buffer(-clean_m, join_style="mitre")
    return oriented_without_small_holes(closed.simplify(simplify_m, preserve_topology=True), min_hole_m2)


def oriented_without_small_holes(geom, min_hole_m2: float = MIN_HOLE_M2):
    """The polygons of geom without holes under min_hole_m2 (union artefacts, not blocks), rings
    oriented so the road lies left of every exterior and hole edge; one Polygon or a MultiPolygon."""
    parts = []
    for poly in _polygons(geom):
        holes = [h for h in poly.interiors if Polygon(h).area >= min_hole_m2]
        parts.append(orient(Polygon(poly.exterior, holes), sign=1.0))
    return parts[0] if len(parts) == 1 else MultiPolygon(parts)


def walls_from_area(area, z_min: float, z_max: float) -> np.ndarray:
    """(n, 6) wall segments x0, y0, x1, y1, z_min, z_max: every edge of every boundary ring."""
    rows = []
    for poly in _polygons(area):
        for ring in [poly.exterior, *poly.interiors]:
            xy = np.asarray(ring.coords)[:, :2]
            seg = np.hstack([xy[:-1], xy[1:]])
            seg = seg[np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1]) > 1e-9]
            rows.append(seg)
    seg = np.vstack(rows)
    z = np.tile([z_min, z_max], (len(seg), 1))
    return np.hstack([seg, z]).astype(np.float64)


def triangulate_area(area, z: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Road surface triangles of the area at height z: (vertices (n, 3) f64, faces (m, 3) i32)."""
    verts, faces, offset = [], [], 0
    for poly in _polygons(area):
        v, f = triangulate_polygon(poly, engine="earcut")
        v = np.asarray(v, dtype=np.float64)
        verts.append(np.hstack([v, np.full((len(v), 1), z)]))
        faces.append(np.asarray(f, dtype=np.int64) + offset)
        offset += len(v)
    return np.vstack(verts), np.vstack(faces).astype(np.int32)


# ------------------------------------------------------------------ road graph


def road_graph(roads, tol_m: float = 0.5) -> RoadGraph:
    """Split every centre-line where it ends or meets another; merge nodes closer than tol_m.

    Node degree then reads as road topology: 1 a dead end, 2 a joint, 3 a T, 4 a crossing.
    """
    lines = [r.line() for r in roads]
    cuts = [{0.0, ln.length} for ln in lines]
    for a in range(len(lines)):
        for b in range(a + 1, len(lines)):
            hit = lines[a].intersection(lines[b])
            if hit.is_empty:
                continue
            pts = (
                [hit]
                if isinstance(hit, Point)
                else [
                    Point(c)
                    for g in getattr(hit, "geoms", [hit])
                    for c in ([g.coords[0]] if isinstance(g, Point) else [g.coords[0], g.coords[-1]])
                ]
            )
            for p in pts:
                cuts[a].add(lines[a].project(p))
                cuts[b].add(lines[b].project(p))
    nodes: list[np.ndarray] = []

    def node_of(xy) -> int:
        for n, q in enumerate(nodes):
            if np.hypot(*(q - xy)) < tol_m:
                return n
        nodes.append(np.asarray(xy, dtype=np.float64))
        return len(nodes) - 1

    edges = []
    for road, line, ds in zip(roads, lines, cuts):
        ds = sorted(ds)
        ids = [node_of(np.asarray(line.interpolate(d).coords[0])) for d in ds]
        for (d0, n0), (d1, n1) in zip(zip(ds, ids), zip(ds[1:], ids[1:])):
            if d1 - d0 > tol_m:
                edges.append((n0, n1, road.name))
    return RoadGraph(np.array(nodes).reshape(-1, 2), edges)


# ------------------------------------------------------------------ the whole scenario


def build_scenario(
    name: str,
    roads,
    route_points,
    *,
    closed: bool,
    spacing_m: float = 10.0,
    spawns=None,
    metadata: dict | None = None,
    cell_m: float = DEFAULT_CELL_M,
) -> Scenario:
    """A flat (single-height) scenario from roads and a route polyline along their centre-lines.

    spawns: (n, 4) x, y, z, heading_rad, or None for one pose at the route start.
    """
    heights = {float(r.z_m) for r in roads}
    if len(heights) != 1:
        raise ValueError(f"build_scenario makes one flat surface; roads have heights {sorted(heights)}")
    z = heights.pop()
    area = drivable_area(roads)
    walls = walls_from_area(area, z - WALL_BELOW_M, z + WALL_ABOVE_M)
    vertices, faces = triangulate_area(area, z)
    route = resample_route(np.asarray(route_points, dtype=np.float64)[:, :2], spacing_m, closed)
    route[:, 2] = z
    spawns = spawn_from_route(route) if spawns is None else np.asarray(spawns, dtype=np.float64)
    meta = dict(metadata or {})
    meta.setdefault("area_m2", float(area.area))
    return Scenario(
        name=name,
        walls=walls,
        vertices=vertices,
        faces=faces,
        route=route,
        route_closed=bool(closed),
        spawns=spawns.reshape(-1, 4),
        metadata=meta,
        cell_m=cell_m,
    )


__all__ = [
    "Road",
    "RoadGraph",
    "arc_points",
    "fillet_corner",
    "polyline_length",
    "resample_route",
    "spawn_from_route",
    "buffer_road",
    "drivable_area",
    "oriented_without_small_holes",
    "walls_from_area",
    "triangulate_area",
    "road_graph",
    "build_scenario",
]
