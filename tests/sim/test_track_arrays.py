"""The track's Taichi-free arrays against plain per-face Python: `surface_arrays` must give the bits
the kernels read before it was vectorised."""

import numpy as np
import pytest

from taichi_ads.scenario.store import load_scenario
from taichi_ads.sim.track import _BIG, surface_arrays


def reference_surface(tri):
    """Face by face, as TrackFields did it: inward edge lines of the counter-clockwise triangle, and
    the plane through its first vertex from a 2 x 2 solve."""
    nf = max(1, len(tri))
    edges = np.full((nf, 9), 0.0)
    edges[:, 2::3] = _BIG
    plane = np.zeros((nf, 5))
    usable = np.zeros(nf, bool)
    for f, (a, b, c) in enumerate(tri):
        area2 = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        if abs(area2) < 1e-12:
            continue
        usable[f] = True
        if area2 < 0:
            b, c = c, b
        for e, (p, q) in enumerate(((a, b), (b, c), (c, a))):
            ex, ey = q[0] - p[0], q[1] - p[1]
            n = np.array([-ey, ex]) / np.hypot(ex, ey)
            edges[f, 3 * e : 3 * e + 3] = (n[0], n[1], n[0] * p[0] + n[1] * p[1])
        m = np.array([[b[0] - a[0], b[1] - a[1]], [c[0] - a[0], c[1] - a[1]]])
        gx, gy = np.linalg.solve(m, np.array([b[2] - a[2], c[2] - a[2]]))
        plane[f] = (a[0], a[1], a[2], gx + 0.0, gy + 0.0)
    return edges, plane, usable


def _same(got, want):
    for g, w in zip(got, want):
        assert g.shape == w.shape and g.dtype == w.dtype
        assert np.array_equal(g, w)  # every bit: -0 and +0 alike, and the f32 casts the kernels read
        if g.dtype != bool:
            assert np.array_equal(g.astype(np.float32).view(np.int32), w.astype(np.float32).view(np.int32))


def test_surface_arrays_equal_the_face_loop_on_random_triangles():
    rng = np.random.default_rng(5)
    tri = rng.uniform(-50.0, 50.0, (400, 3, 3))
    tri[::7, 2] = tri[::7, 1]  # degenerate: two vertices the same
    tri[::11, :, 2] = 3.0  # level faces (slopes must read +0)
    tri[::13, 2, :2] = 0.5 * (tri[::13, 0, :2] + tri[::13, 1, :2])  # degenerate: collinear
    _same(surface_arrays(tri), reference_surface(tri))


def test_surface_arrays_equal_the_face_loop_on_the_town_and_without_faces():
    sc = load_scenario("town")
    tri = np.asarray(sc.vertices, np.float64)[np.asarray(sc.faces, np.int64)]
    _same(surface_arrays(tri), reference_surface(tri))
    _same(surface_arrays(np.zeros((0, 3, 3))), reference_surface(np.zeros((0, 3, 3))))


@pytest.mark.shared
def test_surface_arrays_equal_the_face_loop_on_a_city_with_levels(shared_osm_dir):
    """San Diego's extract: I-5 and its ramps make sloped and stacked faces."""
    sc = load_scenario("san_diego")
    tri = np.asarray(sc.vertices, np.float64)[np.asarray(sc.faces, np.int64)]
    assert len(tri) > 5_000 and np.ptp(tri[:, :, 2]) > 5.0
    _same(surface_arrays(tri), reference_surface(tri))
