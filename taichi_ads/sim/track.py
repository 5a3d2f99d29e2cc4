"""`TrackFields`: one `Scenario` uploaded to Taichi once, read-only in kernels.

Owns the geometry queries every car makes each step: the road height and slope under a point,
ray-vs-wall distance (a DDA walk through the wall grid, so its cost does not grow with the map),
car-rectangle-vs-wall contact and the one-way rule's "wrong way here?" (the way piece under a
point, `scenario.oneway`). Grid sizes are fixed for the object's life, so they are plain
attributes baked into kernels. The arrays it uploads come from `track_arrays` (NumPy alone); this
module allocates, uploads and queries them. Imports the scenario contract and `sim.track_arrays`.
"""

import numpy as np
import taichi as ti

from ..scenario.core import Scenario
from .track_arrays import _BIG, track_arrays

_EDGE_TOL_M = 1e-3  # a point this close outside a triangle edge still counts as on it [m]
_U_TOL = 1e-6  # a ray through a wall's end point still hits it (shared corners are closed)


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
        """Every field is allocated before any data goes in: Taichi puts the fields allocated between two
        uploads or launches into one SNode tree, and its LLVM backends hold at most 512 trees per
        process (a 513th corrupts the runtime: Taichi 1.7)."""
        self.scenario = scenario
        arrays = track_arrays(scenario)
        for name, value in arrays.consts.items():
            setattr(self, name, value)
        for name, arr in arrays.fields.items():  # (n,) scalar or (n, k) vector fields, f32 or i32
            dtype = ti.f32 if arr.dtype == np.float32 else ti.i32
            field = ti.Vector.field(arr.shape[1], dtype, shape=len(arr)) if arr.ndim == 2 else ti.field(dtype, len(arr))
            setattr(self, name, field)
        for name, arr in arrays.fields.items():
            getattr(self, name).from_numpy(arr)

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
