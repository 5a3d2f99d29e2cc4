"""The `Scenario`: a road network as plain NumPy arrays, the contract between builders and the simulator.

Builders (the built-in town, the OSM importer) produce it; `sim.track` uploads it to Taichi once.
No Taichi here. Units are metres and radians in a local east-north frame; z is up.
"""

from __future__ import annotations

import hashlib
import io
import json
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

DEFAULT_CELL_M = 10.0
DEFAULT_LIMIT_MPS = 50.0 / 3.6  # the speed limit of routes without limits of their own: 50 km/h [m/s]


@dataclass(frozen=True)
class GridIndex:
    """A uniform grid over the plane in CSR form: cell c holds items[start[c]:start[c + 1]].

    Cells are numbered c = iy * nx + ix from `origin`; an item sits in every cell it touches.
    """

    origin: tuple[float, float]  # (x, y) of the grid's lower-left corner [m]
    cell_m: float  # cell edge [m]
    nx: int
    ny: int
    start: np.ndarray  # (nx * ny + 1,) i32 offsets into items
    items: np.ndarray  # (n_entries,) i32 item indices

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        return (int(np.floor((x - self.origin[0]) / self.cell_m)), int(np.floor((y - self.origin[1]) / self.cell_m)))

    def items_in(self, ix: int, iy: int) -> np.ndarray:
        if not (0 <= ix < self.nx and 0 <= iy < self.ny):
            return self.items[:0]
        c = iy * self.nx + ix
        return self.items[self.start[c] : self.start[c + 1]]


def _segments_hit_boxes(seg: np.ndarray, box: np.ndarray) -> np.ndarray:
    """Liang-Barsky, row by row: does segment i (x0, y0, x1, y1) meet the closed box i (x0, y0, x1, y1)?
    Clips t in [0, 1] by each side in turn; a segment parallel to a side and outside it misses."""
    x0, y0, x1, y1 = seg.T
    dx, dy = x1 - x0, y1 - y0
    t0, t1 = np.zeros(len(seg)), np.ones(len(seg))
    ok = np.ones(len(seg), dtype=bool)
    for p, q in ((-dx, x0 - box[:, 0]), (dx, box[:, 2] - x0), (-dy, y0 - box[:, 1]), (dy, box[:, 3] - y0)):
        flat = p == 0.0
        ok &= ~(flat & (q < 0.0))
        r = q / np.where(flat, 1.0, p)
        t0 = np.where(p < 0.0, np.maximum(t0, r), t0)
        t1 = np.where(p > 0.0, np.minimum(t1, r), t1)
    return ok & (t0 <= t1)


def build_grid(
    bounds: tuple[float, float, float, float], cell_m: float, item_boxes: np.ndarray, segments: np.ndarray | None = None
) -> GridIndex:
    """Index items by the cells their bounding boxes touch (or, for segments, the cells they cross).

    bounds: (xmin, ymin, xmax, ymax) of the area to cover [m]; item_boxes: (n, 4) per item bbox.
    segments: optional (n, 4) x0, y0, x1, y1; when given, only cells the segment really crosses.
    Each cell lists its items in item order. In NumPy: a Python loop over the items took about 1 s
    per city in every process that drives it.
    """
    pad = cell_m * 0.5
    ox, oy = bounds[0] - pad, bounds[1] - pad
    nx = max(1, int(np.ceil((bounds[2] + pad - ox) / cell_m)))
    ny = max(1, int(np.ceil((bounds[3] + pad - oy) / cell_m)))
    boxes = np.asarray(item_boxes, dtype=np.float64).reshape(-1, 4)

    def cell_range(lo, hi, origin, n):
        return (
            np.clip(np.floor((lo - origin) / cell_m), 0, n - 1).astype(np.int64),
            np.clip(np.floor((hi - origin) / cell_m), 0, n - 1).astype(np.int64),
        )

    ix0, ix1 = cell_range(boxes[:, 0], boxes[:, 2], ox, nx)
    iy0, iy1 = cell_range(boxes[:, 1], boxes[:, 3], oy, ny)
    # every (item, cell) pair of each item's cell rectangle, item by item, row by row
    width = ix1 - ix0 + 1
    per_item = width * (iy1 - iy0 + 1)
    item = np.repeat(np.arange(len(boxes)), per_item)
    k = np.arange(len(item)) - np.repeat(np.cumsum(per_item) - per_item, per_item)
    ix = ix0[item] + k % width[item]
    iy = iy0[item] + k // width[item]
    if segments is not None and len(item):
        multi = per_item[item] > 1  # a segment in one cell crosses it
        cx0, cy0 = ox + ix[multi] * cell_m, oy + iy[multi] * cell_m
        keep = np.ones(len(item), dtype=bool)
        keep[multi] = _segments_hit_boxes(
            np.asarray(segments, dtype=np.float64)[item[multi]],
            np.stack([cx0, cy0, cx0 + cell_m, cy0 + cell_m], axis=1),
        )
        item, ix, iy = item[keep], ix[keep], iy[keep]
    cell = iy * nx + ix
    order = np.argsort(cell, kind="stable")  # within a cell, item order
    start = np.zeros(nx * ny + 1, dtype=np.int32)
    start[1:] = np.cumsum(np.bincount(cell, minlength=nx * ny))
    return GridIndex((float(ox), float(oy)), float(cell_m), nx, ny, start, item[order].astype(np.int32))


@dataclass(frozen=True)
class Scenario:
    """A drivable road network: walls, the 2.5D surface, a route and spawn poses."""

    name: str
    walls: np.ndarray  # (n_walls, 6) f64: x0, y0, x1, y1 [m], z_min, z_max [m] of the wall
    vertices: np.ndarray  # (n_vertices, 3) f64: x, y, z of the road surface [m]
    faces: np.ndarray  # (n_faces, 3) i32: vertex indices of each surface triangle
    route: np.ndarray  # (n_waypoints, 3) f64: x, y, z of the ordered route waypoints [m]
    route_closed: bool  # True: the last waypoint joins the first (a loop; laps accumulate)
    spawns: np.ndarray  # (n_spawns, 4) f64: x, y, z [m], heading [rad, 0 = east, ccw]
    metadata: dict = field(default_factory=dict)  # source, credits, origin lat/lon, build info
    cell_m: float = DEFAULT_CELL_M  # grid cell edge for walls and surface [m]
    # (n_pieces, 8) f64 the one-way rule's way pieces: x0, y0, x1, y1 [m] (the allowed direction),
    # z_min, z_max [m], half width [m], oneway (1, or 0: two-way or a junction area); see scenario.oneway
    way_pieces: np.ndarray = field(default_factory=lambda: np.zeros((0, 8)))
    # routes 1, 2, ... of a scenario with several (`route: {random: ...}`), each (waypoints (n, 3) f64
    # [m], closed, spawn (4,) f64 x, y, z [m], heading [rad]); route 0 is `route`, `route_closed`, spawns[0]
    more_routes: tuple = ()
    # the speed limit of each route's segments, one (n_segments,) f64 array [m/s] per route (route 0
    # first); empty: DEFAULT_LIMIT_MPS everywhere (the town, maps built before limits were read)
    route_limits: tuple = ()

    def __post_init__(self):
        if len(self.route) < 2:
            raise ValueError("a route needs at least 2 waypoints")
        if len(self.spawns) < 1:
            raise ValueError("a scenario needs at least one spawn pose")
        if any(len(wp) < 2 for wp, _, _ in self.more_routes):
            raise ValueError("a route needs at least 2 waypoints")
        if self.route_limits:
            if len(self.route_limits) != self.n_routes:
                raise ValueError(f"{len(self.route_limits)} routes' speed limits for {self.n_routes} routes")
            for r, lim in enumerate(self.route_limits):
                if len(lim) != self._n_segments(r):
                    raise ValueError(f"route {r} has {self._n_segments(r)} segments, {len(lim)} speed limits")

    @property
    def n_routes(self) -> int:
        return 1 + len(self.more_routes)

    def _n_segments(self, r: int) -> int:
        wp, closed = (self.route, self.route_closed) if r == 0 else self.more_routes[r - 1][:2]
        return len(wp) if closed else len(wp) - 1

    def limits_of(self, r: int) -> np.ndarray:
        """(n_segments,) f64 the speed limit of each segment of route r [m/s]."""
        if self.route_limits:
            return np.asarray(self.route_limits[r], np.float64)
        return np.full(self._n_segments(r), DEFAULT_LIMIT_MPS)

    def with_route(self, r: int) -> "Scenario":
        """This map with route r as its only route (route 0: this scenario unchanged). The arrays are
        shared, not copied."""
        limits = (self.route_limits[r],) if self.route_limits else ()
        if r == 0:
            return self if not self.more_routes else replace(self, more_routes=(), route_limits=limits)
        wp, closed, spawn = self.more_routes[r - 1]
        return replace(
            self,
            route=wp,
            route_closed=bool(closed),
            spawns=np.asarray(spawn, np.float64).reshape(1, 4),
            more_routes=(),
            route_limits=limits,
        )

    # ------------------------------------------------------------ derived, cached

    @cached_property
    def route_s(self) -> np.ndarray:
        """(n_waypoints + closed,) arc length at each waypoint [m]; for a loop the last entry is the lap."""
        pts = self.route[:, :2]
        if self.route_closed:
            pts = np.vstack([pts, pts[:1]])
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        return np.concatenate([[0.0], np.cumsum(seg)])

    @cached_property
    def route_segments(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Segment starts (n, 3), vectors (n, 3) [m] and plan lengths (n,) [m]; a loop's last one closes it."""
        pts = np.asarray(self.route, dtype=np.float64)
        nxt = np.roll(pts, -1, axis=0) if self.route_closed else pts[1:]
        a = pts[: len(nxt)]
        vec = nxt - a
        return a, vec, np.linalg.norm(vec[:, :2], axis=1)

    @cached_property
    def digest(self) -> str:
        """A hash of everything the simulator reads (arrays, loop flag, cell size): two scenarios with the
        same digest drive identically, so a process can share their uploaded fields."""
        h = hashlib.sha256()
        for name in self._ARRAYS:
            arr = np.ascontiguousarray(getattr(self, name))
            h.update(f"{name}{arr.dtype}{arr.shape}".encode())
            h.update(arr.tobytes())
        h.update(repr((self.route_closed, float(self.cell_m))).encode())
        for wp, closed, spawn in self.more_routes:  # absent on a one-route map: its digest is unchanged
            h.update(
                np.ascontiguousarray(wp, np.float64).tobytes()
                + repr(bool(closed)).encode()
                + np.ascontiguousarray(spawn, np.float64).tobytes()
            )
        for lim in self.route_limits:  # absent where a map has no limits of its own
            h.update(b"limits" + np.ascontiguousarray(lim, np.float64).tobytes())
        return h.hexdigest()

    @property
    def route_length_m(self) -> float:
        return float(self.route_s[-1])

    @cached_property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of walls, surface and route [m]."""
        xs = np.concatenate([self.walls[:, 0], self.walls[:, 2], self.vertices[:, 0], self.route[:, 0]])
        ys = np.concatenate([self.walls[:, 1], self.walls[:, 3], self.vertices[:, 1], self.route[:, 1]])
        return float(xs.min()), float(ys.min()), float(xs.max()), float(ys.max())

    @cached_property
    def wall_grid(self) -> GridIndex:
        w = self.walls
        boxes = np.stack(
            [
                np.minimum(w[:, 0], w[:, 2]),
                np.minimum(w[:, 1], w[:, 3]),
                np.maximum(w[:, 0], w[:, 2]),
                np.maximum(w[:, 1], w[:, 3]),
            ],
            axis=1,
        )
        return build_grid(self.bounds, self.cell_m, boxes, segments=w[:, :4])

    @cached_property
    def way_piece_grid(self) -> GridIndex:
        """The way pieces by the cells their band (centre-line +- half width) may touch; the walls' grid."""
        p = np.asarray(self.way_pieces, dtype=np.float64).reshape(-1, 8)
        r = p[:, 6]
        boxes = np.stack(
            [
                np.minimum(p[:, 0], p[:, 2]) - r,
                np.minimum(p[:, 1], p[:, 3]) - r,
                np.maximum(p[:, 0], p[:, 2]) + r,
                np.maximum(p[:, 1], p[:, 3]) + r,
            ],
            axis=1,
        )
        return build_grid(self.bounds, self.cell_m, boxes)

    @cached_property
    def surface_grid(self) -> GridIndex:
        tri = self.vertices[self.faces][:, :, :2]
        boxes = np.concatenate([tri.min(axis=1), tri.max(axis=1)], axis=1)
        return build_grid(self.bounds, self.cell_m, boxes)

    def surface_z(self, x: float, y: float) -> float | None:
        """Road height under (x, y) by barycentric interpolation, or None off the road (reference use)."""
        ix, iy = self.surface_grid.cell_of(x, y)
        for f in self.surface_grid.items_in(ix, iy):
            a, b, c = self.vertices[self.faces[f]]
            d = (b[1] - c[1]) * (a[0] - c[0]) + (c[0] - b[0]) * (a[1] - c[1])
            if d == 0.0:
                continue
            l1 = ((b[1] - c[1]) * (x - c[0]) + (c[0] - b[0]) * (y - c[1])) / d
            l2 = ((c[1] - a[1]) * (x - c[0]) + (a[0] - c[0]) * (y - c[1])) / d
            l3 = 1.0 - l1 - l2
            if min(l1, l2, l3) >= -1e-9:
                return float(l1 * a[2] + l2 * b[2] + l3 * c[2])
        return None

    # ------------------------------------------------------------ persistence

    _ARRAYS = ("walls", "vertices", "faces", "route", "spawns", "way_pieces")

    def to_npz_bytes(self) -> bytes:
        buf = io.BytesIO()
        meta = {"name": self.name, "route_closed": self.route_closed, "cell_m": self.cell_m, "metadata": self.metadata}
        more = {}
        if self.more_routes:
            more = {
                "more_routes_xyz": np.vstack([wp for wp, _, _ in self.more_routes]),
                "more_routes_n": np.array([len(wp) for wp, _, _ in self.more_routes], np.int64),
                "more_routes_closed": np.array([bool(c) for _, c, _ in self.more_routes]),
                "more_routes_spawn": np.array([np.asarray(s, np.float64).reshape(4) for _, _, s in self.more_routes]),
            }
        if self.route_limits:
            more["route_limits"] = np.concatenate([np.asarray(lim, np.float64) for lim in self.route_limits])
        np.savez_compressed(
            buf,
            meta=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8),
            **{k: getattr(self, k) for k in self._ARRAYS},
            **more,
        )
        return buf.getvalue()

    @classmethod
    def from_npz_bytes(cls, data: bytes) -> "Scenario":
        with np.load(io.BytesIO(data)) as z:
            meta = json.loads(z["meta"].tobytes().decode())
            arrays = {k: z[k] for k in cls._ARRAYS if k in z}  # way_pieces came later
            more = ()
            if "more_routes_n" in z:
                parts = np.split(z["more_routes_xyz"], np.cumsum(z["more_routes_n"])[:-1])
                more = tuple(
                    (wp, bool(c), s) for wp, c, s in zip(parts, z["more_routes_closed"], z["more_routes_spawn"])
                )
            flat = z["route_limits"] if "route_limits" in z else None
        sc = cls(
            name=meta["name"],
            route_closed=meta["route_closed"],
            cell_m=meta["cell_m"],
            metadata=meta["metadata"],
            more_routes=more,
            **arrays,
        )
        if flat is None:
            return sc
        counts = [sc._n_segments(r) for r in range(sc.n_routes)]
        return replace(sc, route_limits=tuple(np.split(flat, np.cumsum(counts)[:-1])))
