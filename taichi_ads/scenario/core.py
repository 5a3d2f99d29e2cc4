"""The `Scenario`: a road network as plain NumPy arrays, the contract between builders and the simulator.

Builders (the built-in town, the OSM importer) produce it; `sim.track` uploads it to Taichi once.
No Taichi here. Units are metres and radians in a local east-north frame; z is up.
"""

from __future__ import annotations

import hashlib
import io
import json
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

DEFAULT_CELL_M = 10.0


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
        return (int(np.floor((x - self.origin[0]) / self.cell_m)),
                int(np.floor((y - self.origin[1]) / self.cell_m)))

    def items_in(self, ix: int, iy: int) -> np.ndarray:
        if not (0 <= ix < self.nx and 0 <= iy < self.ny):
            return self.items[:0]
        c = iy * self.nx + ix
        return self.items[self.start[c]:self.start[c + 1]]


def _segment_hits_box(x0, y0, x1, y1, bx0, by0, bx1, by1) -> bool:
    """Liang-Barsky: does the segment meet the closed box?"""
    t0, t1 = 0.0, 1.0
    dx, dy = x1 - x0, y1 - y0
    for p, q in ((-dx, x0 - bx0), (dx, bx1 - x0), (-dy, y0 - by0), (dy, by1 - y0)):
        if p == 0.0:
            if q < 0.0:
                return False
        else:
            r = q / p
            if p < 0.0:
                t0 = max(t0, r)
            else:
                t1 = min(t1, r)
            if t0 > t1:
                return False
    return True


def build_grid(bounds: tuple[float, float, float, float], cell_m: float,
               item_boxes: np.ndarray, segments: np.ndarray | None = None) -> GridIndex:
    """Index items by the cells their bounding boxes touch (or, for segments, the cells they cross).

    bounds: (xmin, ymin, xmax, ymax) of the area to cover [m]; item_boxes: (n, 4) per item bbox.
    segments: optional (n, 4) x0, y0, x1, y1; when given, only cells the segment really crosses.
    """
    pad = cell_m * 0.5
    ox, oy = bounds[0] - pad, bounds[1] - pad
    nx = max(1, int(np.ceil((bounds[2] + pad - ox) / cell_m)))
    ny = max(1, int(np.ceil((bounds[3] + pad - oy) / cell_m)))
    cells: list[list[int]] = [[] for _ in range(nx * ny)]
    for n, (bx0, by0, bx1, by1) in enumerate(np.asarray(item_boxes, dtype=np.float64)):
        ix0 = min(max(int(np.floor((bx0 - ox) / cell_m)), 0), nx - 1)
        ix1 = min(max(int(np.floor((bx1 - ox) / cell_m)), 0), nx - 1)
        iy0 = min(max(int(np.floor((by0 - oy) / cell_m)), 0), ny - 1)
        iy1 = min(max(int(np.floor((by1 - oy) / cell_m)), 0), ny - 1)
        for iy in range(iy0, iy1 + 1):
            for ix in range(ix0, ix1 + 1):
                if segments is not None and (ix1 > ix0 or iy1 > iy0):
                    cx0, cy0 = ox + ix * cell_m, oy + iy * cell_m
                    if not _segment_hits_box(*segments[n], cx0, cy0, cx0 + cell_m, cy0 + cell_m):
                        continue
                cells[iy * nx + ix].append(n)
    counts = np.array([len(c) for c in cells], dtype=np.int64)
    start = np.zeros(nx * ny + 1, dtype=np.int32)
    start[1:] = np.cumsum(counts)
    items = np.array([i for c in cells for i in c], dtype=np.int32)
    return GridIndex((float(ox), float(oy)), float(cell_m), nx, ny, start, items)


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

    def __post_init__(self):
        if len(self.route) < 2:
            raise ValueError("a route needs at least 2 waypoints")
        if len(self.spawns) < 1:
            raise ValueError("a scenario needs at least one spawn pose")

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
        boxes = np.stack([np.minimum(w[:, 0], w[:, 2]), np.minimum(w[:, 1], w[:, 3]),
                          np.maximum(w[:, 0], w[:, 2]), np.maximum(w[:, 1], w[:, 3])], axis=1)
        return build_grid(self.bounds, self.cell_m, boxes, segments=w[:, :4])

    @cached_property
    def way_piece_grid(self) -> GridIndex:
        """The way pieces by the cells their band (centre-line +- half width) may touch; the walls' grid."""
        p = np.asarray(self.way_pieces, dtype=np.float64).reshape(-1, 8)
        r = p[:, 6]
        boxes = np.stack([np.minimum(p[:, 0], p[:, 2]) - r, np.minimum(p[:, 1], p[:, 3]) - r,
                          np.maximum(p[:, 0], p[:, 2]) + r, np.maximum(p[:, 1], p[:, 3]) + r], axis=1)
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
        meta = {"name": self.name, "route_closed": self.route_closed, "cell_m": self.cell_m,
                "metadata": self.metadata}
        np.savez_compressed(buf, meta=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8),
                            **{k: getattr(self, k) for k in self._ARRAYS})
        return buf.getvalue()

    @classmethod
    def from_npz_bytes(cls, data: bytes) -> "Scenario":
        with np.load(io.BytesIO(data)) as z:
            meta = json.loads(z["meta"].tobytes().decode())
            arrays = {k: z[k] for k in cls._ARRAYS if k in z}  # way_pieces came later
        return cls(name=meta["name"], route_closed=meta["route_closed"], cell_m=meta["cell_m"],
                   metadata=meta["metadata"], **arrays)
