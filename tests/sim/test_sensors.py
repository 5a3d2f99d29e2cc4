"""Ray casting and surface queries of TrackFields / SensorFields against shapely and hand answers."""

import math

import numpy as np
import pytest
import taichi as ti
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, MultiLineString, Point

from .. import sim_helpers as H
from taichi_ads.scenario.core import Scenario
from taichi_ads.sim.sensors import SensorFields, ray_offsets_rad
from taichi_ads.sim.track import TrackFields

N_PROBE = 256


@ti.data_oriented
class RayProbe:
    """Casts a batch of arbitrary rays through one TrackFields."""

    def __init__(self, track):
        self.track = track
        self.rays = ti.field(ti.f32, shape=(N_PROBE, 6))  # (n, 6) ox, oy, dx, dy, length, z
        self.out = ti.field(ti.f32, shape=N_PROBE)  # (n,) hit distance [m]

    @ti.kernel
    def _cast(self, n: ti.i32):
        for r in range(n):
            self.out[r] = self.track.ray_distance(
                self.rays[r, 0], self.rays[r, 1], self.rays[r, 2], self.rays[r, 3], self.rays[r, 4], self.rays[r, 5]
            )

    def cast(self, rays: np.ndarray) -> np.ndarray:
        buf = np.zeros((N_PROBE, 6), np.float32)
        buf[: len(rays)] = rays
        self.rays.from_numpy(buf)
        self._cast(len(rays))
        return self.out.to_numpy()[: len(rays)].astype(np.float64)


def random_map(rng, n_vertices=14, radius=30.0, cell_m=5.0, n_inner=6) -> Scenario:
    """A closed star-shaped polygon of walls plus a few loose inner segments with random z ranges."""
    ang = np.sort(rng.uniform(0.0, 2 * np.pi, n_vertices))
    rad = rng.uniform(0.6, 1.0, n_vertices) * radius
    pts = np.stack([rad * np.cos(ang), rad * np.sin(ang)], 1)
    walls = [[*pts[k], *pts[(k + 1) % n_vertices], -1.0, 4.0] for k in range(n_vertices)]
    for _ in range(n_inner):
        a = rng.uniform(-0.5, 0.5, 2) * radius
        b = a + rng.uniform(-8.0, 8.0, 2)
        z0 = rng.uniform(-1.0, 2.0)
        walls.append([*a, *b, z0, z0 + rng.uniform(0.2, 2.0)])
    v, f = H.rect_faces(-radius, -radius, radius, radius)
    return Scenario(
        "random",
        np.array(walls),
        v,
        f.astype(np.int32),
        np.array([[0.0, 0, 0], [1.0, 0, 0]]),
        False,
        np.array([[0.0, 0.0, 0.0, 0.0]]),
        cell_m=cell_m,
    )


def shapely_distance(sc: Scenario, ray) -> float:
    ox, oy, dx, dy, length, z = ray
    segs = [((w[0], w[1]), (w[2], w[3])) for w in sc.walls if w[4] <= z <= w[5]]
    hit = LineString([(ox, oy), (ox + length * dx, oy + length * dy)]).intersection(MultiLineString(segs))
    return length if hit.is_empty else Point(ox, oy).distance(hit)


def random_rays(rng, n, radius, length=(5.0, 80.0)):
    a = rng.uniform(0, 2 * np.pi, n)
    o = rng.uniform(-0.45, 0.45, (n, 2)) * radius
    return np.stack([o[:, 0], o[:, 1], np.cos(a), np.sin(a), rng.uniform(*length, n), rng.uniform(-0.5, 3.0, n)], 1)


@pytest.fixture(scope="module")
def maps():
    rng = np.random.default_rng(7)
    out = []
    for cell in (4.0, 10.0, 25.0):
        sc = random_map(rng, cell_m=cell)
        out.append((sc, RayProbe(TrackFields(sc))))
    return out


def test_ray_distance_matches_shapely_on_random_poses(maps):
    rng = np.random.default_rng(11)
    for sc, probe in maps:
        rays = random_rays(rng, 200, 30.0)
        rays[:, :4] = rays[:, :4].astype(np.float32)  # the kernel sees f32 inputs
        got = probe.cast(rays)
        want = np.array([shapely_distance(sc, r) for r in rays])
        assert np.any(want < rays[:, 4]) and np.any(want == rays[:, 4])  # both hits and misses
        np.testing.assert_allclose(got, want, atol=1e-4, rtol=0)


@settings(max_examples=40, deadline=None)
@given(
    x=st.floats(-60, 60),
    y=st.floats(-60, 60),
    a=st.floats(0, 2 * math.pi),
    length=st.floats(0.5, 200.0),
    z=st.floats(-2.0, 5.0),
)
def test_ray_never_exceeds_its_length(maps, x, y, a, length, z):
    _, probe = maps[0]
    d = probe.cast(np.array([[x, y, math.cos(a), math.sin(a), length, z]]))[0]
    assert 0.0 <= d <= np.float32(length)


def test_walls_outside_the_ray_height_are_not_hit():
    walls = np.array([[10.0, -5.0, 10.0, 5.0, 1.0, 3.0]])  # a wall from z 1 to 3, 10 m ahead
    v, f = H.rect_faces(-5.0, -5.0, 15.0, 5.0)
    sc = Scenario(
        "zwall", walls, v, f.astype(np.int32), np.array([[0.0, 0, 0], [1.0, 0, 0]]), False, np.array([[0.0, 0, 0, 0]])
    )
    probe = RayProbe(TrackFields(sc))
    got = probe.cast(np.array([[0, 0, 1, 0, 20, z] for z in (0.5, 1.0, 2.0, 3.0, 3.5)], float))
    np.testing.assert_allclose(got, [20.0, 10.0, 10.0, 10.0, 20.0], atol=1e-5)


def test_grid_walk_finds_walls_many_cells_away():
    """A 5 m grid over 400 m: hits 300 m away, from inside and from outside the grid."""
    walls = np.array(
        [
            [300.0, -20.0, 300.0, 20.0, -1.0, 3.0],
            [-100.0, -20.0, -100.0, 20.0, -1.0, 3.0],
            [0.0, 150.0, 40.0, 190.0, -1.0, 3.0],
        ]
    )
    v, f = H.rect_faces(-100.0, -20.0, 300.0, 20.0)
    sc = Scenario(
        "long",
        walls,
        v,
        f.astype(np.int32),
        np.array([[0.0, 0, 0], [1.0, 0, 0]]),
        False,
        np.array([[0.0, 0, 0, 0]]),
        cell_m=5.0,
    )
    probe = RayProbe(TrackFields(sc))
    d45 = math.sqrt(0.5)
    rays = np.array(
        [
            [0.0, 0.0, 1.0, 0.0, 500.0, 0.5],  # 300 m east
            [0.0, 0.0, -1.0, 0.0, 500.0, 0.5],  # 100 m west
            [0.0, 0.0, 1.0, 0.0, 250.0, 0.5],  # too short: its length
            [-400.0, 0.0, 1.0, 0.0, 500.0, 0.5],  # starts 300 m outside the grid, hits x = -100
            [0.0, 0.0, 0.0, 1.0, 500.0, 0.5],  # north: the diagonal wall at (0, 150)
            [0.0, 0.0, d45, d45, 500.0, 0.5],  # diagonal, parallel to the third wall: crosses ~140 cells, no hit
        ]
    )
    got = probe.cast(rays)
    want = np.array([shapely_distance(sc, r) for r in rays])
    np.testing.assert_allclose(got, want, atol=1e-4)
    np.testing.assert_allclose(got, [300.0, 100.0, 250.0, 300.0, 150.0, 500.0], atol=1e-4)


def test_sensor_rays_fan_from_right_to_left_in_a_corridor():
    """Corridor half width 4 m, end wall at x = 100: the car at x = 40 facing east."""
    cfg = H.cfg(sensors={"count": 5, "length_m": 100.0, "spread_deg": 180.0, "origin_ahead_m": 1.5})
    track = TrackFields(H.corridor(100.0, 4.0))
    sensors = SensorFields(cfg, 2)

    @ti.kernel
    def cast():
        for i in range(2):
            sensors.cast(i, track, 40.0, 1.0 * i, 0.0, 0.0)

    cast()
    d = sensors.distances.to_numpy()
    np.testing.assert_allclose(d[0], [4.0, 4.0 * math.sqrt(2), 58.5, 4.0 * math.sqrt(2), 4.0], rtol=1e-5)
    np.testing.assert_allclose(d[1], [5.0, 5.0 * math.sqrt(2), 58.5, 3.0 * math.sqrt(2), 3.0], rtol=1e-5)
    assert ray_offsets_rad(1, 180.0) == [0.0]


def test_surface_height_and_gradient_on_a_tilted_plane():
    track = TrackFields(H.tilted_plane(0.05))
    out = ti.field(ti.f32, shape=(3, 3))

    @ti.kernel
    def probe():
        for r in range(1):
            for k in ti.static(range(3)):
                px = ti.static((10.0, 300.0, 5000.0)[k])  # the last is off the surface
                z, gx, gy = track.surface_height_and_grad(px, 3.0, 7.0)
                out[k, 0], out[k, 1], out[k, 2] = z, gx, gy

    probe()
    got = out.to_numpy()
    np.testing.assert_allclose(got[0], [0.5, 0.05, 0.0], atol=1e-5)
    np.testing.assert_allclose(got[1], [15.0, 0.05, 0.0], atol=1e-4)
    np.testing.assert_allclose(got[2], [7.0, 0.0, 0.0], atol=1e-6)  # off-surface: last z, flat


def _surface_reference(tri: np.ndarray, x: float, y: float, z_last: float) -> tuple[float, float, float]:
    """The height query read plainly: of the triangles holding (x, y), the one whose plane height is
    nearest z_last gives (z, dz/dx, dz/dy); none: (z_last, 0, 0)."""
    best, out = math.inf, (z_last, 0.0, 0.0)
    for a, b, c in tri:
        d = [(q[0] - p[0]) * (y - p[1]) - (q[1] - p[1]) * (x - p[0]) for p, q in ((a, b), (b, c), (c, a))]
        if min(d) >= 0 or max(d) <= 0:
            m = np.array([[b[0] - a[0], b[1] - a[1]], [c[0] - a[0], c[1] - a[1]]])
            gx, gy = np.linalg.solve(m, [b[2] - a[2], c[2] - a[2]])
            z = a[2] + gx * (x - a[0]) + gy * (y - a[1])
            if abs(z - z_last) < best:
                best, out = abs(z - z_last), (z, gx, gy)
    return out


@pytest.mark.slow
def test_level_cells_skip_the_triangles_and_answer_as_the_full_search():
    """A level square (z = 2), a ramp beside it and a level deck at z = 6 over part of the square: the
    cells of the square alone are level (the deck's, the ramp's and those they share are not), and on
    random points, on and off the road, at the level height and at others, the kernel answers as the
    plain search over every triangle."""
    from taichi_ads.sim.track_arrays import level_cell_z, _BIG

    parts = [
        H.rect_faces(0.0, 0.0, 40.0, 40.0, z=lambda x, y: 2.0),
        H.rect_faces(40.0, 0.0, 80.0, 40.0, z=lambda x, y: 2.0 + 0.1 * (x - 40.0), start=4),
        H.rect_faces(10.0, 25.0, 30.0, 35.0, z=lambda x, y: 6.0, start=8),
    ]
    v = np.concatenate([p[0] for p in parts])
    f = np.concatenate([p[1] for p in parts]).astype(np.int32)
    route = np.array([[1.0, 5.0, 2.0], [70.0, 5.0, 5.0]])
    sc = Scenario("level and ramp", np.zeros((0, 6)), v, f, route, False, np.array([[1.0, 5.0, 2.0, 0.0]]))
    track = TrackFields(sc)
    level = track.surf_level_z.to_numpy().reshape(track.ny, track.nx)
    cx = (np.arange(track.nx) + 0.5) * track.cell_m + track.origin_x
    cy = (np.arange(track.ny) + 0.5) * track.cell_m + track.origin_y
    inside_square = (cx[None, :] > 10) & (cx[None, :] < 30) & (cy[:, None] > 5) & (cy[:, None] < 15)
    assert np.all(level[inside_square] == 2.0)
    assert np.all(level[(cx[None, :] > 50) & (cy[:, None] > 5) & (cy[:, None] < 35)] == np.float32(_BIG))  # ramp
    assert np.all(
        level[(cx[None, :] > 15) & (cx[None, :] < 25) & (cy[:, None] > 27) & (cy[:, None] < 33)] == np.float32(_BIG)
    )  # square and deck
    plane = np.zeros((2, 5), np.float32)
    plane[1, 3] = -0.0
    one_cell = type("Grid", (), {"start": np.array([0, 2]), "items": np.array([0, 1])})
    assert level_cell_z(one_cell, plane, np.array([True, True]))[0] == np.float32(_BIG)  # a -0 slope: not level

    rng = np.random.default_rng(11)
    n = 3000
    pts = np.stack(
        [
            rng.uniform(-5.0, 85.0, n),
            rng.uniform(-5.0, 45.0, n),
            np.where(rng.uniform(0, 1, n) < 0.6, 2.0, rng.uniform(0.0, 8.0, n)),
        ],
        1,
    ).astype(np.float32)
    pts_f = ti.Vector.field(3, ti.f32, shape=n)
    pts_f.from_numpy(pts)
    out = ti.Vector.field(3, ti.f32, shape=n)

    @ti.kernel
    def probe():
        for r in range(n):
            z, gx, gy = track.surface_height_and_grad(pts_f[r][0], pts_f[r][1], pts_f[r][2])
            out[r] = ti.Vector([z, gx, gy])

    probe()
    got = out.to_numpy()
    tri = v[f]
    edges = [(a, b) for t in tri for a, b in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0]))]
    checked = 0
    for (x, y, z_last), g in zip(pts.astype(np.float64), got):
        if min(LineString([a[:2], b[:2]]).distance(Point(x, y)) for a, b in edges) < 0.01:
            continue  # within 1 cm of an edge: f32 may round to either side
        np.testing.assert_allclose(g, _surface_reference(tri, x, y, z_last), atol=2e-5)
        checked += 1
    assert checked > 0.95 * n
