"""The arrays a `TrackFields` uploads, built from a `Scenario` with NumPy alone (no Taichi), vectorised.

`track_arrays(scenario)` gives every field's contents by name, in the order TrackFields allocates
them, and the constants its kernels bake in (grid origin and size, counts, the one-route shortcut,
the spawn's place on the route). Padding keeps every field at least one long: a padding wall or
one-way piece has a z range no car is in, a padding face has edges no point is inside.
Imports numpy and the scenario contract.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..scenario.core import Scenario
from ..scenario.spawns import project_on_route

_BIG = 1e30


def _route_arrays(sc: Scenario):
    """Per-segment start, vector, length and the signed turn at its end (radians / pi)."""
    a, vec, length = sc.route_segments
    a, vec = a[:, :2], vec[:, :2]
    ang = np.arctan2(vec[:, 1], vec[:, 0])
    d = np.roll(ang, -1) - ang  # the next segment's heading less this one's (a loop's last: the first's)
    turn = (d + np.pi) % (2.0 * np.pi) - np.pi
    if not sc.route_closed:
        turn[-1:] = 0.0  # an open route's last segment turns nowhere
    return a, vec, length, turn / np.pi


def _cell_of_entry(grid) -> np.ndarray:
    """The cell of each entry of a CSR grid index."""
    return np.repeat(np.arange(len(grid.start) - 1), np.diff(grid.start))


def level_cell_z(grid, plane: np.ndarray, usable: np.ndarray) -> np.ndarray:
    """(n_cells,) f32: the height of a cell whose triangles (those that can hold a point) all lie level at
    one height with slopes of +0, as the kernel reads them; else _BIG, which is no car's height. There the
    height query answers (that height, 0, 0) whether or not the point is on a triangle, once the car is at
    that height, so the kernel skips the triangle loop: most of a city's cells, all of a flat one's."""
    cell = _cell_of_entry(grid)
    items = np.asarray(grid.items, np.int64)
    keep = usable[items]
    cell, items = cell[keep], items[keep]
    n_cells = len(grid.start) - 1
    gx, gy, z = plane[items, 3], plane[items, 4], plane[items, 2]
    level = np.ones(n_cells, bool)
    np.logical_and.at(level, cell, (gx == 0) & (gy == 0) & ~np.signbit(gx) & ~np.signbit(gy))
    lo, hi = np.full(n_cells, np.inf, np.float32), np.full(n_cells, -np.inf, np.float32)
    np.minimum.at(lo, cell, z)
    np.maximum.at(hi, cell, z)
    level &= (np.bincount(cell, minlength=n_cells) > 0) & (lo == hi)
    return np.where(level, lo, np.float32(_BIG)).astype(np.float32)


def surface_arrays(tri: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(edges (nf, 9), plane (nf, 5), usable (nf,)) of triangles (nf, 3, 3) [m], f64, vectorised: per
    face its three inward edge lines (nx, ny, offset; counter-clockwise order) and the plane through
    its first vertex (ax, ay, az, dz/dx, dz/dy). A degenerate face (or the one padding face of a map
    without any) keeps edges that contain no point, offsets _BIG. Taichi-free: the kernels read these."""
    tri = np.asarray(tri, np.float64).reshape(-1, 3, 3)
    nf = max(1, len(tri))
    edges = np.zeros((nf, 9))
    edges[:, 2::3] = _BIG
    plane = np.zeros((nf, 5))
    usable = np.zeros(nf, bool)
    if not len(tri):
        return edges, plane, usable
    a, b, c = tri[:, 0], tri[:, 1].copy(), tri[:, 2].copy()
    area2 = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    usable[:] = np.abs(area2) >= 1e-12
    cw = area2 < 0
    b[cw], c[cw] = tri[cw, 2], tri[cw, 1]  # counter-clockwise
    f = np.flatnonzero(usable)
    for e, (p, q) in enumerate(((a, b), (b, c), (c, a))):
        ex, ey = q[f, 0] - p[f, 0], q[f, 1] - p[f, 1]
        h = np.hypot(ex, ey)
        nx, ny = -ey / h, ex / h  # inward for a ccw triangle
        edges[f, 3 * e], edges[f, 3 * e + 1], edges[f, 3 * e + 2] = nx, ny, nx * p[f, 0] + ny * p[f, 1]
    # plane z = az + gx (x - ax) + gy (y - ay)
    m = np.stack([b[f, :2] - a[f, :2], c[f, :2] - a[f, :2]], axis=1)
    g = np.linalg.solve(m, np.stack([b[f, 2] - a[f, 2], c[f, 2] - a[f, 2]], axis=1)[..., None])[..., 0]
    plane[f] = np.column_stack([a[f], g + 0.0])  # + 0.0: a level face's -0 slope is +0
    return edges, plane, usable


def oneway_cells(grid, oneway: np.ndarray) -> np.ndarray:
    """(n_cells,) i32: 1 where a one-way piece is listed; elsewhere `wrong_way` is false and skips its loop."""
    out = np.zeros(len(grid.start) - 1, bool)
    np.logical_or.at(out, _cell_of_entry(grid), oneway[np.asarray(grid.items, np.int64)])
    return out.astype(np.int32)


@dataclass(frozen=True)
class TrackArrays:
    """fields: name -> f32 or i32 array, (n,) for a scalar field or (n, k) for a k-vector field, in
    allocation order; consts: name -> Python value the kernels read as a compile-time constant."""

    fields: dict
    consts: dict


def _grid(name: str, grid, fields: dict) -> None:
    """A grid index (walls, faces or one-way pieces on the shared cells): CSR offsets (n_cells + 1,) and
    the item index of each entry (n_entries,), padded to one entry."""
    fields[f"{name}_start"] = grid.start.astype(np.int32)
    fields[f"{name}_items"] = np.resize(grid.items.astype(np.int32), max(1, len(grid.items)))


def _padded(rows: np.ndarray, n_cols: int, pad) -> np.ndarray:
    """rows (n, n_cols) as f32, or one padding row `pad` when there are none."""
    out = np.tile(np.asarray(pad, np.float32), (max(1, len(rows)), 1))
    if len(rows):
        out[:] = rows[:, :n_cols]
    return out


def track_arrays(sc: Scenario) -> TrackArrays:
    """Walls, surface, one-way pieces and routes of a scenario as the kernels read them (f32 / i32)."""
    wg, sg, pg = sc.wall_grid, sc.surface_grid, sc.way_piece_grid
    assert (sg.origin, sg.cell_m, sg.nx, sg.ny) == (wg.origin, wg.cell_m, wg.nx, wg.ny)
    assert (pg.origin, pg.cell_m, pg.nx, pg.ny) == (wg.origin, wg.cell_m, wg.nx, wg.ny)
    f: dict = {}
    walls = np.asarray(sc.walls, dtype=np.float64).reshape(-1, 6)
    f["wall_seg"] = _padded(walls[:, :4], 4, [0.0] * 4)  # x0, y0, x1, y1 [m]
    f["wall_z"] = _padded(walls[:, 4:6], 2, [_BIG, -_BIG])  # z_min, z_max [m]; padding: never hit
    _grid("wall", wg, f)

    # surface: triangles as three inward edge lines and a plane through the first vertex
    tri = np.asarray(sc.vertices, np.float64)[np.asarray(sc.faces, np.int64)]  # (nf, 3, 3)
    edges, plane, usable = surface_arrays(tri)
    f["tri_edges"] = edges.astype(np.float32)  # 3 x (nx, ny, offset) [m]
    f["tri_plane"] = plane.astype(np.float32)  # ax, ay, az [m], dz/dx, dz/dy
    _grid("surf", sg, f)
    f["surf_level_z"] = level_cell_z(sg, f["tri_plane"], usable)  # a level cell's height [m], or _BIG

    # one-way rule: way pieces (scenario.oneway) indexed on the walls' grid by their bands
    pieces = np.asarray(sc.way_pieces, np.float64).reshape(-1, 8)
    f["piece_seg"] = _padded(pieces[:, :4], 4, [0.0] * 4)  # x0, y0, x1, y1 [m], the allowed direction
    f["piece_info"] = _padded(pieces[:, 4:8], 4, [_BIG, -_BIG, 0.0, 0.0])  # z range, half width [m], oneway
    _grid("piece", pg, f)
    f["piece_oneway_cell"] = oneway_cells(pg, f["piece_info"][:, 3] > 0.5)  # 1: a one-way piece is listed

    # routes (a scenario may hold several), concatenated: route r's waypoints start at route_wp0[r],
    # its arc lengths at route_s0[r] and its segments at route_seg0[r]; kernels index them locally
    # (segment k of route r is seg_*[route_seg0[r] + k]), so one route reads as before
    routes = [sc.with_route(r) for r in range(sc.n_routes)]
    parts = [_route_arrays(rs) for rs in routes]
    n_wp = [len(rs.route) for rs in routes]
    n_s = [len(rs.route_s) for rs in routes]
    n_seg = [len(p[0]) for p in parts]
    starts = lambda n: np.concatenate([[0], np.cumsum(n)[:-1]]).astype(np.int32)  # noqa: E731
    f["route"] = np.vstack([np.asarray(rs.route, np.float32) for rs in routes])  # x, y, z [m], all routes
    f["route_s"] = np.concatenate([np.asarray(rs.route_s, np.float32) for rs in routes])  # arc length [m]
    f["seg_vec"] = np.vstack([p[1].astype(np.float32) for p in parts])  # end - start [m]
    f["seg_len"] = np.concatenate([p[2].astype(np.float32) for p in parts])  # [m]
    f["seg_turn"] = np.concatenate([p[3].astype(np.float32) for p in parts])  # turn at its end [rad / pi]
    f["seg_limit"] = np.concatenate([sc.limits_of(r) for r in range(sc.n_routes)]).astype(np.float32)  # [m/s]
    f["route_wp0"] = starts(n_wp)  # first waypoint of route r
    f["route_nwp"] = np.asarray(n_wp, np.int32)
    f["route_s0"] = starts(n_s)  # first arc length of route r
    f["route_seg0"] = starts(n_seg)  # first segment of route r
    f["route_nseg"] = np.asarray(n_seg, np.int32)
    f["route_closed"] = np.array([rs.route_closed for rs in routes], np.int32)  # 1: route r is a loop
    f["route_len"] = np.array([rs.route_s[-1] for rs in routes], np.float32)  # length (a loop: the lap) [m]

    spawn = tuple(float(v) for v in sc.spawns[0])  # x, y, z [m], heading [rad]
    spawn_segment, spawn_s = project_on_route(sc, spawn[0], spawn[1])
    consts = {
        "origin_x": float(wg.origin[0]),
        "origin_y": float(wg.origin[1]),
        "cell_m": float(wg.cell_m),
        "nx": int(wg.nx),
        "ny": int(wg.ny),
        "n_walls": len(walls),
        "n_faces": len(tri),
        "n_pieces": len(pieces),
        "n_routes": sc.n_routes,
        "n_waypoints": sum(n_wp),
        "n_segments": sum(n_seg),
        # one route: its sizes baked into kernels as constants (TrackFields' `*_of` funcs), so a
        # one-route map compiles to the code it did before maps held several, and gives the same bits
        "one_route": sc.n_routes == 1,
        "lap_m": float(sc.route_s[-1]),
        "closed0": bool(sc.route_closed),
        "n_wp0": n_wp[0],
        "n_seg0": n_seg[0],
        "spawn": spawn,
        "spawn_segment": spawn_segment,
        "spawn_s": spawn_s,
    }
    return TrackArrays(f, consts)
