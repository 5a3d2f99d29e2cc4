"""The route check against shapely and hand-worked cases, and its use by the city builder."""

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString

from taichi_ads.errors import ScenarioError
from taichi_ads.scenario.city import build_city
from taichi_ads.scenario.core import Scenario
from taichi_ads.scenario.explore import explore_route
from taichi_ads.scenario.roads import RoadMap, Way
from taichi_ads.scenario.route_check import CLEARANCE_M, check_route, clearance_per_piece, densify, grades, surface_gaps


def _box_road(length=100.0, half_width=4.0, z=0.0, walls_z=(-1.0, 4.0)):
    """A straight road along x from 0 to `length`, walls along both kerbs, a two-triangle surface."""
    walls = []
    for y in (-half_width, half_width):
        for x0 in np.arange(0.0, length, 5.0):
            walls.append([x0, y, min(x0 + 5.0, length), y, z + walls_z[0], z + walls_z[1]])
    v = np.array([[0, -half_width, z], [length, -half_width, z], [length, half_width, z], [0, half_width, z]], float)
    f = np.array([[0, 1, 2], [0, 2, 3]], np.int32)
    return np.array(walls), v, f


def _scenario(walls, verts, faces, route, closed=False):
    return Scenario(
        name="t",
        walls=np.asarray(walls, float).reshape(-1, 6),
        vertices=verts,
        faces=faces,
        route=np.asarray(route, float),
        route_closed=closed,
        spawns=np.zeros((1, 4)),
    )


def test_clearance_matches_shapely_over_every_wall():
    rng = np.random.default_rng(7)
    walls = np.zeros((300, 6))
    walls[:, :2] = rng.uniform(0, 60, (300, 2))
    walls[:, 2:4] = walls[:, :2] + rng.normal(0, 3, (300, 2))
    walls[:, 4] = rng.uniform(-2, 4, 300)
    walls[:, 5] = walls[:, 4] + rng.uniform(0.5, 5, 300)
    pts = np.column_stack([np.linspace(0, 60, 40), 30 + 10 * np.sin(np.linspace(0, 6, 40)), np.linspace(0, 3, 40)])
    got = clearance_per_piece(walls, pts)
    for k in range(len(pts) - 1):
        piece = LineString(pts[k : k + 2, :2])
        zlo, zhi = min(pts[k, 2], pts[k + 1, 2]), max(pts[k, 2], pts[k + 1, 2])
        d = [piece.distance(LineString([w[:2], w[2:4]])) for w in walls if zlo <= w[5] and zhi >= w[4]]
        want = min(d) if d else np.inf
        if want <= 5.0 * CLEARANCE_M:  # the check reports distances up to this far
            assert got[k] == pytest.approx(want, abs=1e-9)
        else:
            assert got[k] > 5.0 * CLEARANCE_M


def test_clearance_on_a_straight_road_and_walls_at_other_heights():
    walls, v, f = _box_road(half_width=4.0)
    centre = _scenario(walls, v, f, [[0, 0, 0], [100, 0, 0]])
    assert check_route(centre).min_clearance_m == pytest.approx(4.0)
    assert check_route(centre).ok
    kerb = check_route(centre, np.array([[0, 3.5, 0], [100, 3.5, 0]]), False)
    assert kerb.min_clearance_m == pytest.approx(0.5)
    fails = [x for x in kerb.failures if x.check == "clearance"]
    assert len(fails) == 1 and fails[0].s_from_m == 0.0 and fails[0].s_to_m == pytest.approx(100.0)
    # the same walls 10 m up (a deck above) do not bound a route at ground level
    high = _scenario(walls + np.array([0, 0, 0, 0, 10, 10]), v, f, [[0, 3.5, 0], [100, 3.5, 0]])
    assert not check_route(high).failed("clearance")


def test_grade_over_ten_metres():
    walls, v, f = _box_road()
    ramp = np.column_stack([np.arange(0, 101, 10.0), np.zeros(11), np.zeros(11)])
    ramp[5:, 2] = 1.0  # a 1 m step between 40 and 50 m: 10 %
    pts, s, _ = densify(ramp, False)
    assert grades(pts, s, False).max() == pytest.approx(0.1)
    ramp[5:, 2] = 2.0  # 20 %
    sc = _scenario(walls, v, f, ramp)
    check = check_route(sc)
    grade = [x for x in check.failures if x.check == "grade"]
    assert check.max_grade == pytest.approx(0.2) and len(grade) == 1
    assert 30.0 <= grade[0].s_from_m <= 40.0 and 50.0 <= grade[0].s_to_m <= 55.0  # the climb from 40 to 50 m


def test_level_follows_the_surface_at_the_route_height():
    walls, v, f = _box_road()
    up = v.copy()
    up[:, 2] = 6.0  # a deck at 6 m over the street at 0 m, same plan
    verts = np.vstack([v, up])
    faces = np.vstack([f, f + 4]).astype(np.int32)
    on_deck = np.array([[0, 0, 6.0], [100, 0, 6.0]])
    sc = _scenario(walls, verts, faces, on_deck)
    assert not check_route(sc).failed("level")
    floating = _scenario(walls, v, f, on_deck)  # no deck: the route floats 6 m over the street
    gaps = surface_gaps(floating, densify(on_deck, False)[0])
    assert np.allclose(gaps, 6.0)
    assert check_route(floating).failed("level")
    off = check_route(floating, np.array([[0, 0, 0], [150, 0, 0]]), False)  # runs off the road's end
    level = [x for x in off.failures if x.check == "level"]
    assert level and level[-1].s_from_m == pytest.approx(101.0, abs=1.01) and not np.isfinite(level[-1].worst)


def test_turn_rule_catches_a_hairpin():
    walls, v, f = _box_road(length=200, half_width=60)
    hairpin = np.array([[0, 0, 0], [50, 0, 0], [55, 2, 0], [50, 4, 0], [0, 4, 0]], float)
    check = check_route(_scenario(walls, v, f, hairpin))
    assert check.failed("turn") and check.max_turn_deg > 150
    gentle = np.array([[0, 0, 0], [50, 0, 0], [90, 30, 0], [120, 80, 0]], float)
    assert not check_route(_scenario(walls, v, f, gentle)).failed("turn")


def _way(i, name, xy, width, oneway=False, node0=None):
    xy = np.asarray(xy, float)
    nodes = np.arange(len(xy)) + (node0 if node0 is not None else 100 * i)
    return Way(
        id=i,
        name=name,
        highway="residential",
        node_ids=nodes.astype(np.int64),
        xy=xy,
        width_m=width,
        width_rule="width",
        layer=0,
        bridge=False,
        tunnel=False,
        oneway=oneway,
    )


def test_via_route_on_a_too_narrow_street_names_where_and_which_check():
    ways = [
        _way(1, "Wide Road", [[-200, 0], [0, 0]], 10.0, node0=1),
        _way(2, "Narrow Lane", [[0, 0], [200, 0]], 1.6, node0=2),
    ]  # 0.8 m from the route to each kerb
    rm = RoadMap("hand-made.osm", 0.0, 0.0, ways)
    with pytest.raises(ScenarioError) as e:
        build_city(rm, name="narrow", route=("via", [(-150.0, 0.0), (150.0, 0.0)]))
    msg = e.value.line()
    assert "clearance" in msg and "Narrow Lane" in msg and "m along the route" in msg
    ok = build_city(rm, name="wide", route=("via", [(-150.0, 0.0), (-20.0, 0.0)]))
    assert ok.metadata["route_check"]["ok"]


def _grid_map(n=4, block=250.0, narrow_row=None):
    """An n x n street grid; the streets of row `narrow_row` are 1.6 m wide (too narrow to pass)."""
    ways, nid = [], {}

    def node(i, j):
        return nid.setdefault((i, j), len(nid) + 1)

    k = 1
    for j in range(n):
        for i in range(n - 1):
            w = 1.6 if j == narrow_row else 10.0
            xy = [[i * block, j * block], [(i + 1) * block, j * block]]
            ways.append(
                Way(
                    k,
                    f"Row {j}",
                    "primary",
                    np.array([node(i, j), node(i + 1, j)], np.int64),
                    np.array(xy),
                    w,
                    "width",
                    0,
                    False,
                    False,
                    False,
                )
            )
            k += 1
    for i in range(n):
        for j in range(n - 1):
            xy = [[i * block, j * block], [i * block, (j + 1) * block]]
            ways.append(
                Way(
                    k,
                    f"Column {i}",
                    "primary",
                    np.array([node(i, j), node(i, j + 1)], np.int64),
                    np.array(xy),
                    10.0,
                    "width",
                    0,
                    False,
                    False,
                    False,
                )
            )
            k += 1
    return RoadMap("grid.osm", 0.0, 0.0, ways)


def test_explore_skips_candidates_the_check_fails():
    rm = _grid_map()
    first = explore_route(rm, length_m=1000.0)
    rejected = []

    def accept(rt):
        if not rejected:
            rejected.append(rt.waypoints)
            return False
        return True

    second = explore_route(rm, length_m=1000.0, accept=accept)
    assert np.array_equal(rejected[0], first.waypoints)
    assert not np.array_equal(second.waypoints, first.waypoints)


def test_explored_city_route_avoids_a_street_too_narrow_to_pass():
    rm = _grid_map(narrow_row=1)
    sc = build_city(rm, name="grid", route=("explore", 1000.0))
    assert sc.metadata["route_check"]["ok"], sc.metadata["route_check"]
    near_row = np.abs(sc.route[:, 1] - 250.0) < 1.0
    assert not (near_row & (sc.route[:, 0] % 250.0 > 10.0)).any()  # never along row 1


def test_a_car_started_against_a_wall_fails_the_start_check():
    from taichi_ads.scenario.route_check import START_CLEARANCE_M, start_clearance

    walls, v, f = _box_road(half_width=4.0)
    sc = _scenario(walls, v, f, [[10, 0, 0], [100, 0, 0]])
    assert start_clearance(walls, [10, 0, 0, 0]) == pytest.approx(4.0 - 0.9)
    assert check_route(sc).ok and check_route(sc).start_clearance_m == pytest.approx(3.1)
    across = _scenario(walls, v, f, [[10, 0, 0], [100, 0, 0]])
    tight = check_route(across, spawn=[10, 0, 0, np.pi / 2])  # turned across the road: 4.0 - 2.25 m
    assert tight.ok and tight.start_clearance_m == pytest.approx(1.75)
    kerb = check_route(across, spawn=[10, 3.0, 0, 0.0])
    assert kerb.failed("start") and kerb.start_clearance_m == pytest.approx(0.1) and 0.1 < START_CLEARANCE_M
    assert "starts a car 0.10 m from a wall" in kerb.failures[0].describe()


def test_rounded_corners_are_arcs_of_the_radius_tangent_to_both_legs():
    from taichi_ads.scenario.corners import CORNER_RADIUS_M, resample_curved, round_corners

    leg = np.arange(0.0, 51.0, 5.0)
    pts = np.vstack(
        [np.column_stack([leg, 0 * leg, 0 * leg]), np.column_stack([50 + 0 * leg[1:], leg[1:], leg[1:] * 0.02])]
    )  # east, then a left turn north
    line = round_corners(pts)
    centre = np.array([50.0 - CORNER_RADIUS_M, CORNER_RADIUS_M])
    on_arc = (line[:, 0] > 50 - CORNER_RADIUS_M + 1e-6) & (line[:, 1] < CORNER_RADIUS_M - 1e-6)
    assert on_arc.sum() > 5
    assert np.allclose(np.linalg.norm(line[on_arc, :2] - centre, axis=1), CORNER_RADIUS_M, atol=1e-6)
    assert np.all(np.diff(line[:, 2]) >= -1e-12)  # heights still climb along the line
    wp = resample_curved(line, 10.0)
    assert np.array_equal(wp[0], line[0]) and np.array_equal(wp[-1], line[-1])
    gaps = np.linalg.norm(np.diff(wp[:, :2], axis=0), axis=1)
    assert gaps.max() <= 10.0 + 1e-9 and (gaps < 3.0).sum() >= 3  # straights thinned, the arc kept
    # every resampled chord keeps within 0.1 m of the rounded line (shapely as the reference)
    ref = LineString(line[:, :2])
    for a, b in zip(wp[:-1], wp[1:]):
        mid = 0.5 * (a[:2] + b[:2])
        assert ref.distance(shapely.Point(mid)) <= 0.1 + 1e-9


def test_a_loop_is_rounded_at_every_corner_its_seam_included():
    """A 60 m square sampled every 5 m and starting on a corner: every corner, the first included,
    becomes an arc of the radius (centre 5 m inside both legs); the loop starts where it did, near
    that first corner, and ends where it starts."""
    from taichi_ads.scenario.corners import CORNER_RADIUS_M, round_loop

    side = np.arange(0.0, 60.0, 5.0)
    zeros = 0 * side
    pts = np.vstack(
        [
            np.column_stack([side, zeros]),
            np.column_stack([60 + zeros, side]),
            np.column_stack([60 - side, 60 + zeros]),
            np.column_stack([zeros, 60 - side]),
        ]
    )
    pts = np.column_stack([pts, np.zeros(len(pts))])
    line = round_loop(pts)
    assert np.array_equal(line[0], line[-1])
    assert np.linalg.norm(line[0, :2] - pts[0, :2]) <= CORNER_RADIUS_M + 1e-9  # starts beside the first corner,
    assert abs(line[1, 1] - line[0, 1]) < 1e-9 < line[1, 0] - line[0, 0]  # heading east along the first side
    r = CORNER_RADIUS_M
    for corner in ([0, 0], [60, 0], [60, 60], [0, 60]):
        inward = np.sign(np.array([30.0, 30.0]) - corner)
        centre = np.array(corner) + inward * r
        near = np.all(np.abs(line[:, :2] - corner) < r - 1e-6, axis=1)  # inside the corner's r x r box
        assert near.sum() > 5, corner
        assert np.allclose(np.linalg.norm(line[near, :2] - centre, axis=1), r, atol=1e-6), corner
    # the rounded loop's length: four sides less 2 r each, plus a full circle of radius r
    length = np.linalg.norm(np.diff(line[:, :2], axis=0), axis=1).sum()
    assert abs(length - (4 * (60 - 2 * r) + 2 * np.pi * r)) < 0.05
