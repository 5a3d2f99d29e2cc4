"""`TrackFields`: one `Scenario` uploaded to Taichi once, read-only in kernels.

Owns the geometry queries every car makes each step: the road height and slope under a point,
ray-vs-wall distance (a DDA walk through the wall grid, so its cost does not grow with the map),
car-rectangle-vs-wall contact and the one-way rule's "wrong way here?" (the way piece under a
point, `scenario.oneway`). Grid sizes are fixed for the object's life, so they are plain
attributes baked into kernels. Imports only the scenario contract.
"""

import numpy as np
import taichi as ti

from ..scenario.core import Scenario
from ..scenario.spawns import project_on_route

_BIG = 1e30
_EDGE_TOL_M = 1e-3  # a point this close outside a triangle edge still counts as on it [m]
_U_TOL = 1e-6  # a ray through a wall's end point still hits it (shared corners are closed)


def _route_arrays(sc: Scenario):
    """Per-segment start, vector, length and the signed turn at its end (radians / pi)."""
    a, vec, length = sc.route_segments
    a, vec = a[:, :2], vec[:, :2]
    ang = np.arctan2(vec[:, 1], vec[:, 0])
    turn = np.zeros(len(a))
    nseg = len(a)
    for k in range(nseg):
        if k + 1 < nseg or sc.route_closed:
            d = ang[(k + 1) % nseg] - ang[k]
            turn[k] = (d + np.pi) % (2.0 * np.pi) - np.pi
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


@ti.func
def _dda_axis(d, cell, p, t0, cm):
    """One axis of the grid walk: (cell step, ray t at the next cell boundary, t per cell)."""
    step, t_max, t_delta = 1, ti.f32(_BIG), ti.f32(_BIG)
    if d > 0.0:
        t_max = t0 + ((cell + 1) * cm - p) / d
        t_delta = cm / d
    elif d < 0.0:
        step = -1
        t_max = t0 + (cell * cm - p) / d
        t_delta = -cm / d
    return step, t_max, t_delta


_SHARED: dict[str, "TrackFields"] = {}  # Scenario.digest -> its uploaded fields, for this process


def shared_track(scenario: Scenario) -> "TrackFields":
    """The one `TrackFields` of this map in this process. Rollouts of every network shape, batch size and
    evaluation on the same map read the same read-only fields, so its grids and planes are built and
    uploaded once per process (about 1.6 s on a city) instead of once per Rollout. Taichi never frees a
    field, so keeping them costs nothing that a fresh copy would not."""
    key = scenario.digest
    if key not in _SHARED:
        _SHARED[key] = TrackFields(scenario)
    return _SHARED[key]


@ti.data_oriented
class TrackFields:
    """Walls, surface and route of one scenario with their grid indexes (CSR)."""

    def __init__(self, scenario: Scenario):
        """Every field is allocated before any data goes in (`_pending`, then `_upload`): Taichi puts the
        fields allocated between two uploads or launches into one SNode tree, and its LLVM backends hold
        at most 512 trees per process (a 513th corrupts the runtime: Taichi 1.7)."""
        sc = scenario
        self.scenario = sc
        self._pending: list = []  # (field, array) uploads
        walls = np.asarray(sc.walls, dtype=np.float64).reshape(-1, 6)
        self.n_walls = len(walls)
        wg = sc.wall_grid
        # kernel-time constants: the grid never changes for this object
        self.origin_x, self.origin_y = float(wg.origin[0]), float(wg.origin[1])
        self.cell_m = float(wg.cell_m)
        self.nx, self.ny = int(wg.nx), int(wg.ny)

        nw = max(1, self.n_walls)
        self.wall_seg = ti.Vector.field(4, ti.f32, shape=nw)  # (n_walls,) x0, y0, x1, y1 [m]
        self.wall_z = ti.Vector.field(2, ti.f32, shape=nw)  # (n_walls,) z_min, z_max [m]
        self.wall_start, self.wall_items = self._grid_fields(wg)  # CSR offsets per cell, wall index per entry
        seg = np.zeros((nw, 4), np.float32)
        zr = np.tile(np.array([_BIG, -_BIG], np.float32), (nw, 1))  # padding wall: never hit
        if self.n_walls:
            seg[:] = walls[:, :4]
            zr[:] = walls[:, 4:6]
        self._pending.append((self.wall_seg, seg))
        self._pending.append((self.wall_z, zr))

        # surface: triangles as three inward edge lines and a plane through the first vertex
        sg = sc.surface_grid
        assert (sg.origin, sg.cell_m, sg.nx, sg.ny) == (wg.origin, wg.cell_m, wg.nx, wg.ny)
        tri = np.asarray(sc.vertices, np.float64)[np.asarray(sc.faces, np.int64)]  # (nf, 3, 3)
        nf = max(1, len(tri))
        self.n_faces = len(tri)
        self.tri_edges = ti.Vector.field(9, ti.f32, shape=nf)  # (n_faces,) 3 x (nx, ny, offset) [m]
        self.tri_plane = ti.Vector.field(5, ti.f32, shape=nf)  # (n_faces,) ax, ay, az [m], dz/dx, dz/dy
        self.surf_start, self.surf_items = self._grid_fields(sg)  # CSR offsets per cell, face index per entry
        edges, plane, usable = surface_arrays(tri)
        self._pending.append((self.tri_edges, edges.astype(np.float32)))
        plane32 = plane.astype(np.float32)  # as the kernel reads them
        self._pending.append((self.tri_plane, plane32))
        self.surf_level_z = ti.field(ti.f32, shape=self.nx * self.ny)  # (n_cells,) a level cell's height [m], or _BIG
        self._pending.append((self.surf_level_z, level_cell_z(sg, plane32, usable)))

        # one-way rule: way pieces (scenario.oneway) indexed on the walls' grid by their bands
        pieces = np.asarray(sc.way_pieces, np.float64).reshape(-1, 8)
        pg = sc.way_piece_grid
        assert (pg.origin, pg.cell_m, pg.nx, pg.ny) == (wg.origin, wg.cell_m, wg.nx, wg.ny)
        self.n_pieces = len(pieces)
        npc = max(1, self.n_pieces)
        self.piece_seg = ti.Vector.field(4, ti.f32, shape=npc)  # (n_pieces,) x0, y0, x1, y1 [m], the allowed direction
        self.piece_info = ti.Vector.field(4, ti.f32, shape=npc)  # (n_pieces,) z_min, z_max, half width [m], oneway 1/0
        self.piece_start, self.piece_items = self._grid_fields(pg)  # CSR offsets per cell, piece index per entry
        info = np.tile(np.array([_BIG, -_BIG, 0.0, 0.0], np.float32), (npc, 1))  # padding: holds no height
        seg = np.zeros((npc, 4), np.float32)
        if self.n_pieces:
            seg[:] = pieces[:, :4]
            info[:] = pieces[:, 4:8]
        self._pending.append((self.piece_seg, seg))
        self._pending.append((self.piece_info, info))
        # (n_cells,) 1: a one-way piece is listed in the cell
        self.piece_oneway_cell = ti.field(ti.i32, shape=self.nx * self.ny)
        self._pending.append((self.piece_oneway_cell, oneway_cells(pg, info[:, 3] > 0.5)))

        # routes (a scenario may hold several), concatenated: route r's waypoints start at route_wp0[r],
        # its arc lengths at route_s0[r] and its segments at route_seg0[r]; kernels index them
        # locally (segment k of route r is seg_*[route_seg0[r] + k]), so one route reads as before
        parts = [_route_arrays(sc.with_route(r)) + (sc.with_route(r),) for r in range(sc.n_routes)]
        self.n_routes = sc.n_routes
        n_wp = [len(rs.route) for *_, rs in parts]
        n_s = [len(rs.route_s) for *_, rs in parts]
        n_seg = [len(a) for a, *_ in parts]
        self.n_waypoints, self.n_segments = sum(n_wp), sum(n_seg)  # over all routes
        self.route = ti.Vector.field(3, ti.f32, shape=self.n_waypoints)  # (n_waypoints,) x, y, z [m], all routes
        self.route_s = ti.field(ti.f32, shape=sum(n_s))  # (sum of n_waypoints + closed,) arc length [m]
        self.seg_vec = ti.Vector.field(2, ti.f32, shape=self.n_segments)  # (n_segments,) end - start [m]
        self.seg_len = ti.field(ti.f32, shape=self.n_segments)  # (n_segments,) length [m]
        self.seg_turn = ti.field(ti.f32, shape=self.n_segments)  # (n_segments,) turn at its end [rad / pi]
        self.seg_limit = ti.field(ti.f32, shape=self.n_segments)  # (n_segments,) speed limit there [m/s]
        self.route_wp0 = ti.field(ti.i32, shape=self.n_routes)  # (n_routes,) first waypoint of route r
        self.route_nwp = ti.field(ti.i32, shape=self.n_routes)  # (n_routes,) waypoints of route r
        self.route_s0 = ti.field(ti.i32, shape=self.n_routes)  # (n_routes,) first arc length of route r
        self.route_seg0 = ti.field(ti.i32, shape=self.n_routes)  # (n_routes,) first segment of route r
        self.route_nseg = ti.field(ti.i32, shape=self.n_routes)  # (n_routes,) segments of route r
        self.route_closed = ti.field(ti.i32, shape=self.n_routes)  # (n_routes,) 1: route r is a loop
        self.route_len = ti.field(ti.f32, shape=self.n_routes)  # (n_routes,) length (a loop: the lap) [m]
        # one route: its sizes baked into kernels as constants (the `*_of` funcs), so a one-route map
        # compiles to the code it did before maps held several, and gives the same bits
        self.one_route = self.n_routes == 1
        self.lap_m, self.closed0 = float(sc.route_s[-1]), bool(sc.route_closed)
        self.n_wp0, self.n_seg0 = n_wp[0], n_seg[0]
        self._pending.append((self.route, np.vstack([np.asarray(rs.route, np.float32) for *_, rs in parts])))
        self._pending.append((self.route_s, np.concatenate([np.asarray(rs.route_s, np.float32) for *_, rs in parts])))
        self._pending.append((self.seg_vec, np.vstack([vec.astype(np.float32) for _, vec, *_ in parts])))
        self._pending.append((self.seg_len, np.concatenate([ln.astype(np.float32) for _, _, ln, *_ in parts])))
        self._pending.append((self.seg_turn, np.concatenate([tn.astype(np.float32) for _, _, _, tn, _ in parts])))
        self._pending.append(
            (self.seg_limit, np.concatenate([sc.limits_of(r) for r in range(sc.n_routes)]).astype(np.float32))
        )
        starts = lambda n: np.concatenate([[0], np.cumsum(n)[:-1]]).astype(np.int32)  # noqa: E731
        self._pending.append((self.route_wp0, starts(n_wp)))
        self._pending.append((self.route_nwp, np.asarray(n_wp, np.int32)))
        self._pending.append((self.route_s0, starts(n_s)))
        self._pending.append((self.route_seg0, starts(n_seg)))
        self._pending.append((self.route_nseg, np.asarray(n_seg, np.int32)))
        self._pending.append((self.route_closed, np.array([rs.route_closed for *_, rs in parts], np.int32)))
        self._pending.append((self.route_len, np.array([rs.route_s[-1] for *_, rs in parts], np.float32)))

        # spawn pose (spawns[0]) and where it projects on the route
        self.spawn = tuple(float(v) for v in sc.spawns[0])  # x, y, z [m], heading [rad]
        self.spawn_segment, self.spawn_s = project_on_route(sc, self.spawn[0], self.spawn[1])
        self._upload()

    # ------------------------------------------------------------ routes

    @ti.func
    def limit_of(self, r, k):
        """The speed limit on segment k of route r [m/s]."""
        return self.seg_limit[self.seg0_of(r) + k]

    @ti.func
    def closed_of(self, r):
        """Is route r a loop?"""
        out = False
        if ti.static(self.one_route):
            out = self.closed0
        else:
            out = self.route_closed[r] != 0
        return out

    @ti.func
    def lap_of(self, r):
        """Route r's length (a loop's lap) [m]."""
        out = 0.0
        if ti.static(self.one_route):
            out = self.lap_m
        else:
            out = self.route_len[r]
        return out

    @ti.func
    def n_seg_of(self, r):
        out = 0
        if ti.static(self.one_route):
            out = self.n_seg0
        else:
            out = self.route_nseg[r]
        return out

    @ti.func
    def n_wp_of(self, r):
        out = 0
        if ti.static(self.one_route):
            out = self.n_wp0
        else:
            out = self.route_nwp[r]
        return out

    @ti.func
    def wp0_of(self, r):
        """Route r's first waypoint among all routes' (0 on a one-route map)."""
        out = 0
        if ti.static(not self.one_route):
            out = self.route_wp0[r]
        return out

    @ti.func
    def s0_of(self, r):
        out = 0
        if ti.static(not self.one_route):
            out = self.route_s0[r]
        return out

    @ti.func
    def seg0_of(self, r):
        out = 0
        if ti.static(not self.one_route):
            out = self.route_seg0[r]
        return out

    def _grid_fields(self, grid):
        """A grid index (walls, faces or one-way pieces on the shared cells) as two fields, queued
        for upload: CSR offsets (n_cells + 1,) and the item index of each entry (n_entries,)."""
        n = max(1, len(grid.items))
        start = ti.field(ti.i32, shape=self.nx * self.ny + 1)
        items = ti.field(ti.i32, shape=n)
        self._pending.append((start, grid.start.astype(np.int32)))
        self._pending.append((items, np.resize(grid.items.astype(np.int32), n)))
        return start, items

    def _upload(self) -> None:
        """Copy the scenario's arrays into the fields (once, after all are allocated)."""
        for f, arr in self._pending:
            f.from_numpy(arr)
        self._pending = []

    # ------------------------------------------------------------ grid helpers

    @ti.func
    def _cell_x(self, x):
        return ti.min(ti.max(ti.cast(ti.floor((x - self.origin_x) / self.cell_m), ti.i32), 0), self.nx - 1)

    @ti.func
    def _cell_y(self, y):
        return ti.min(ti.max(ti.cast(ti.floor((y - self.origin_y) / self.cell_m), ti.i32), 0), self.ny - 1)

    # ------------------------------------------------------------ surface

    @ti.func
    def surface_height_and_grad(self, x, y, z_last):
        """(z, dz/dx, dz/dy) of the triangle under (x, y); of several, the one nearest z_last
        (bridges); off the surface: (z_last, 0, 0)."""
        z, gx, gy = z_last, 0.0, 0.0
        best = ti.f32(_BIG)
        c = self._cell_y(y) * self.nx + self._cell_x(x)
        if z_last != self.surf_level_z[c]:  # else the answer is (z_last, 0, 0) on or off the triangles
            for e in range(self.surf_start[c], self.surf_start[c + 1]):
                f = self.surf_items[e]
                ed = self.tri_edges[f]
                d0 = ed[0] * x + ed[1] * y - ed[2]
                d1 = ed[3] * x + ed[4] * y - ed[5]
                d2 = ed[6] * x + ed[7] * y - ed[8]
                if ti.min(d0, ti.min(d1, d2)) >= -_EDGE_TOL_M:
                    pl = self.tri_plane[f]
                    zf = pl[2] + pl[3] * (x - pl[0]) + pl[4] * (y - pl[1])
                    if ti.abs(zf - z_last) < best:
                        best = ti.abs(zf - z_last)
                        z, gx, gy = zf, pl[3], pl[4]
        return z, gx, gy

    # ------------------------------------------------------------ one-way rule

    @ti.func
    def wrong_way(self, x, y, z, heading):
        """Is a car centred at (x, y) with road height z heading more than 90 degrees from the
        direction of the one-way piece it is on? On: the piece with the nearest centre-line (round
        caps) within its half width, of those whose z range holds z; ties to the lower index.
        `scenario.oneway.wrong_way` is the NumPy reference."""
        c = self._cell_y(y) * self.nx + self._cell_x(x)
        best, best_p = ti.f32(_BIG), -1
        dir_x, dir_y, one = 0.0, 0.0, 0.0
        if self.piece_oneway_cell[c] != 0:  # else the nearest piece is two-way whichever it is
            for e in range(self.piece_start[c], self.piece_start[c + 1]):
                p = self.piece_items[e]
                info = self.piece_info[p]
                if info[0] <= z and z <= info[1]:
                    s = self.piece_seg[p]
                    dx, dy = s[2] - s[0], s[3] - s[1]
                    qx, qy = x - s[0], y - s[1]
                    l2 = dx * dx + dy * dy
                    t = 0.0
                    if l2 > 0.0:
                        t = ti.min(ti.max((qx * dx + qy * dy) / l2, 0.0), 1.0)
                    ex, ey = qx - t * dx, qy - t * dy
                    d = ti.sqrt(ex * ex + ey * ey)
                    if d <= info[2] and (d < best or (d == best and p < best_p)):
                        best, best_p = d, p
                        dir_x, dir_y, one = dx, dy, info[3]
        return one > 0.5 and ti.cos(heading) * dir_x + ti.sin(heading) * dir_y < 0.0

    # ------------------------------------------------------------ rays

    @ti.func
    def _ray_hits_in_cell(self, c, ox, oy, dx, dy, z, best):
        """The nearest ray parameter t < best over the walls listed in cell c."""
        for e in range(self.wall_start[c], self.wall_start[c + 1]):
            w = self.wall_items[e]
            zr = self.wall_z[w]
            if zr[0] <= z and z <= zr[1]:
                s = self.wall_seg[w]
                ex, ey = s[2] - s[0], s[3] - s[1]
                den = dx * ey - dy * ex
                qx, qy = s[0] - ox, s[1] - oy
                tn = qx * ey - qy * ex  # t * den
                un = qx * dy - qy * dx  # u * den
                if den < 0.0:
                    den, tn, un = -den, -tn, -un
                # t = tn / den in [0, best), u = un / den in [0, 1]: divide only on a hit
                if den > 0.0 and tn >= 0.0 and tn < best * den and un >= -_U_TOL * den and un <= (1.0 + _U_TOL) * den:
                    best = tn / den
        return best

    @ti.func
    def ray_distance(self, ox, oy, dx, dy, length, z):
        """Distance along the unit direction (dx, dy) to the nearest wall whose z range holds z.

        Amanatides-Woo walk through the wall grid: test the walls of each visited cell, stop once
        the nearest hit lies before the next cell boundary. Returns `length` when nothing is hit.
        """
        best = length
        cm = self.cell_m
        lx, ly = ox - self.origin_x, oy - self.origin_y  # grid-local origin [m]
        w_m, h_m = self.nx * cm, self.ny * cm
        # clip the ray to the grid rectangle (walls never lie outside it)
        t0, t1 = 0.0, length
        if dx != 0.0:
            ta, tb = -lx / dx, (w_m - lx) / dx
            t0, t1 = ti.max(t0, ti.min(ta, tb)), ti.min(t1, ti.max(ta, tb))
        elif lx < 0.0 or lx > w_m:
            t1 = -1.0
        if dy != 0.0:
            ta, tb = -ly / dy, (h_m - ly) / dy
            t0, t1 = ti.max(t0, ti.min(ta, tb)), ti.min(t1, ti.max(ta, tb))
        elif ly < 0.0 or ly > h_m:
            t1 = -1.0
        if t0 <= t1:
            px, py = lx + t0 * dx, ly + t0 * dy
            ix = ti.min(ti.max(ti.cast(ti.floor(px / cm), ti.i32), 0), self.nx - 1)
            iy = ti.min(ti.max(ti.cast(ti.floor(py / cm), ti.i32), 0), self.ny - 1)
            step_x, t_max_x, t_dx = _dda_axis(dx, ix, px, t0, cm)
            step_y, t_max_y, t_dy = _dda_axis(dy, iy, py, t0, cm)
            while True:
                best = self._ray_hits_in_cell(iy * self.nx + ix, ox, oy, dx, dy, z, best)
                t_next = ti.min(t_max_x, t_max_y)
                if best <= t_next or t_next >= t1:
                    break
                if t_max_x < t_max_y:
                    ix += step_x
                    t_max_x += t_dx
                    if ix < 0 or ix >= self.nx:
                        break
                else:
                    iy += step_y
                    t_max_y += t_dy
                    if iy < 0 or iy >= self.ny:
                        break
        return best

    # ------------------------------------------------------------ collision

    @ti.func
    def _segment_hits_box(self, x0, y0, x1, y1, hl, hw):
        """Liang-Barsky: does the segment meet the closed box [-hl, hl] x [-hw, hw]?"""
        t0, t1 = 0.0, 1.0
        dx, dy = x1 - x0, y1 - y0
        ok = True
        for side in ti.static(range(4)):
            p, q = 0.0, 0.0
            if ti.static(side == 0):
                p, q = -dx, x0 + hl
            elif ti.static(side == 1):
                p, q = dx, hl - x0
            elif ti.static(side == 2):
                p, q = -dy, y0 + hw
            else:
                p, q = dy, hw - y0
            if p == 0.0:
                if q < 0.0:
                    ok = False
            else:
                r = q / p
                if p < 0.0:
                    t0 = ti.max(t0, r)
                else:
                    t1 = ti.min(t1, r)
        return ok and t0 <= t1

    @ti.func
    def rect_hits_wall(self, cx, cy, heading, half_len, half_wid, z):
        """Does the car rectangle (centre, heading, half sizes) touch a wall whose z range holds z?"""
        c, s = ti.cos(heading), ti.sin(heading)
        ex = half_len * ti.abs(c) + half_wid * ti.abs(s)
        ey = half_len * ti.abs(s) + half_wid * ti.abs(c)
        ix0, ix1 = self._cell_x(cx - ex), self._cell_x(cx + ex)
        iy0, iy1 = self._cell_y(cy - ey), self._cell_y(cy + ey)
        hit = False
        for iy in range(iy0, iy1 + 1):
            for ix in range(ix0, ix1 + 1):
                cell = iy * self.nx + ix
                for e in range(self.wall_start[cell], self.wall_start[cell + 1]):
                    w = self.wall_items[e]
                    zr = self.wall_z[w]
                    sg = self.wall_seg[w]
                    if (
                        not hit
                        and zr[0] <= z
                        and z <= zr[1]
                        and ti.max(sg[0], sg[2]) >= cx - ex
                        and ti.min(sg[0], sg[2]) <= cx + ex
                        and ti.max(sg[1], sg[3]) >= cy - ey
                        and ti.min(sg[1], sg[3]) <= cy + ey
                    ):
                        ax, ay = sg[0] - cx, sg[1] - cy
                        bx, by = sg[2] - cx, sg[3] - cy
                        hit = self._segment_hits_box(
                            ax * c + ay * s, -ax * s + ay * c, bx * c + by * s, -bx * s + by * c, half_len, half_wid
                        )
                if hit:
                    break
            if hit:
                break
        return hit
