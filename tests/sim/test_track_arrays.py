"""The track's Taichi-free arrays against plain per-face Python: `surface_arrays` must give the bits
the kernels read before it was vectorised."""

import math

import numpy as np
import pytest

from taichi_ads.scenario.store import load_scenario
from taichi_ads.sim.track_arrays import _BIG, surface_arrays, track_arrays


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


def reference_routes(sc):
    """Route by route and segment by segment in plain Python, as TrackFields concatenated them: the
    waypoints, arc lengths, segment vectors (x, y), plan lengths, turns at each end (radians / pi; an open route's
    last turns 0) and speed limits, with each route's first index and count."""
    out = {k: [] for k in ("route", "route_s", "seg_vec", "seg_len", "seg_turn", "seg_limit")}
    firsts = {k: [] for k in ("route_wp0", "route_s0", "route_seg0", "route_nwp", "route_nseg")}
    for r in range(sc.n_routes):
        rs = sc.with_route(r)
        wp = [tuple(p) for p in np.asarray(rs.route, np.float64)]
        pts = wp + [wp[0]] if rs.route_closed else wp
        firsts["route_wp0"].append(len(out["route"]))
        firsts["route_s0"].append(len(out["route_s"]))
        firsts["route_seg0"].append(len(out["seg_len"]))
        firsts["route_nwp"].append(len(wp))
        out["route"] += wp
        out["route_s"] += list(rs.route_s)
        vecs = [(q[0] - p[0], q[1] - p[1]) for p, q in zip(pts[:-1], pts[1:])]
        heads = [math.atan2(v[1], v[0]) for v in vecs]
        for k, v in enumerate(vecs):
            out["seg_vec"].append(v)
            out["seg_len"].append(math.hypot(*v))  # the plan length
            turn = 0.0
            if k + 1 < len(vecs) or rs.route_closed:
                d = heads[(k + 1) % len(vecs)] - heads[k]
                turn = (d + math.pi) % (2.0 * math.pi) - math.pi
            out["seg_turn"].append(turn / math.pi)
        firsts["route_nseg"].append(len(vecs))
        out["seg_limit"] += list(sc.limits_of(r))
    return out, firsts


@pytest.mark.parametrize("ref", ["town", "procedural:1001", "multi"])
def test_track_arrays_equal_plain_python_and_upload_as_they_are(ref):
    from taichi_ads.scenario.city import build_city
    from taichi_ads.sim.track import TrackFields

    from ..scenario.test_route_check import _grid_map

    sc = build_city(_grid_map(), name="g", route=("random", 4, 400.0, 2)) if ref == "multi" else load_scenario(ref)
    got = track_arrays(sc)
    routes, firsts = reference_routes(sc)
    assert got.consts["n_routes"] == sc.n_routes and got.consts["one_route"] == (sc.n_routes == 1)
    for key, want in routes.items():
        want = np.asarray(want, np.float64)
        assert got.fields[key].dtype == np.float32 and got.fields[key].shape == want.shape, key
        tol = 1e-6 if key == "seg_turn" else 0.0  # atan2 of Python floats against NumPy's
        np.testing.assert_allclose(got.fields[key], want.astype(np.float32), rtol=1e-6, atol=tol, err_msg=key)
    for key, want in firsts.items():
        assert got.fields[key].tolist() == want, key
    walls = np.asarray(sc.walls).reshape(-1, 6)
    assert np.array_equal(got.fields["wall_seg"], walls[:, :4].astype(np.float32))
    assert np.array_equal(got.fields["wall_z"], walls[:, 4:6].astype(np.float32))
    assert got.fields["wall_start"][-1] == len(sc.wall_grid.items) and len(got.fields["route_len"]) == sc.n_routes
    fields = TrackFields(sc)
    for key, arr in got.fields.items():  # the upload copies every array as it is
        assert np.array_equal(getattr(fields, key).to_numpy(), arr), key
    for key, value in got.consts.items():
        assert getattr(fields, key) == value, key
