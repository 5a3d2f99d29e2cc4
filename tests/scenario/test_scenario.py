"""Scenario builders and the built-in town: geometry checked against shapely, files against errors."""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import LineString, Point, box
from shapely.ops import unary_union

from taichi_ads.errors import ScenarioError
from taichi_ads.scenario import store
from taichi_ads.scenario.draw import draw_scenario
from taichi_ads.scenario.mesh import buffer_road, drivable_area, fillet_corner, resample_route, road_graph
from taichi_ads.scenario.town import read_roads

TOWN_FILE = store.SCENARIO_DIR / "town.yaml"


@pytest.fixture(scope="module")
def town():
    return store.load_scenario("town", use_cache=False)


@pytest.fixture(scope="module")
def roads():
    return read_roads(TOWN_FILE)


@pytest.fixture(scope="module")
def area(roads):
    return drivable_area(roads)


def point_segment_distance(p: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """(n_points, n_segments) distance from each point to each segment (x0, y0, x1, y1)."""
    a, b = seg[None, :, 0:2], seg[None, :, 2:4]
    d = b - a
    t = np.clip(((p[:, None, :] - a) * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-300), 0.0, 1.0)
    return np.linalg.norm(p[:, None, :] - (a + t[..., None] * d), axis=-1)


# ------------------------------------------------------------------ mesh pieces


def test_fillet_corner_is_tangent_arc_of_given_radius():
    pts, t = fillet_corner([0, 0], [10, 0], [10, 10], 4.0)
    assert t == pytest.approx(4.0)
    np.testing.assert_allclose(pts[0], [6, 0], atol=1e-9)
    np.testing.assert_allclose(pts[-1], [10, 4], atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(pts - [6, 4], axis=1), 4.0, atol=1e-9)


def test_resample_route_divides_a_loop_evenly():
    square = np.array([[0, 0], [100, 0], [100, 100], [0, 100]], dtype=float)
    route = resample_route(square, 9.0, closed=True)
    gaps = np.linalg.norm(np.diff(np.vstack([route, route[:1]])[:, :2], axis=0), axis=1)
    assert len(route) == 44  # 400 m / 9 m rounds to 44 waypoints
    # chords cut the corners, so gaps there are shorter than the 400/44 m arc step
    assert gaps.max() == pytest.approx(400 / 44) and gaps.min() > 0.7 * 400 / 44
    open_route = resample_route(square, 10.0, closed=False)
    np.testing.assert_allclose(open_route[-1, :2], [0, 100])


# ------------------------------------------------------------------ the built-in town


def test_walls_lie_on_the_union_boundary_and_cover_it(town, roads, area):
    boundary = area.boundary
    ends = np.vstack([town.walls[:, 0:2], town.walls[:, 2:4], 0.5 * (town.walls[:, 0:2] + town.walls[:, 2:4])])
    assert max(boundary.distance(Point(p)) for p in ends) < 1e-6
    wall_len = np.hypot(town.walls[:, 2] - town.walls[:, 0], town.walls[:, 3] - town.walls[:, 1]).sum()
    assert wall_len == pytest.approx(boundary.length, rel=1e-9)
    raw = unary_union([buffer_road(r) for r in roads])
    assert raw.symmetric_difference(area).area < 1e-3 * raw.area  # cleaning only trims artefacts
    assert np.all(town.walls[:, 4] == -1.0) and np.all(town.walls[:, 5] == 4.0)


def test_surface_triangles_cover_the_drivable_area(town, area):
    tri = town.vertices[town.faces][:, :, :2]
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    tri_area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]).sum()
    assert tri_area == pytest.approx(area.area, rel=5e-3)
    assert np.all(town.vertices[:, 2] == 0.0)


def test_route_waypoints_stay_inside_clear_of_walls(town, area):
    route = town.route[:, :2]
    mids = 0.5 * (route + np.roll(route, -1, axis=0))  # the chords a car drives between waypoints
    pts = np.vstack([route, mids])
    assert all(area.contains(Point(p)) for p in pts)
    assert point_segment_distance(pts, town.walls[:, :4]).min() >= 1.5


def test_route_is_a_closed_loop_of_about_one_km(town):
    assert town.route_closed
    assert 900.0 <= town.route_length_m <= 1200.0
    gaps = np.diff(town.route_s)
    assert gaps.max() <= 10.5 and gaps.min() >= 8.0


def test_route_corners_are_drivable_radii(town):
    a, b, c = town.route[:, :2], np.roll(town.route[:, :2], -1, 0), np.roll(town.route[:, :2], -2, 0)
    ab, bc, ca = (np.linalg.norm(x - y, axis=1) for x, y in ((a, b), (b, c), (c, a)))
    cross = np.abs((b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0])
    radius = np.where(cross > 1e-9, ab * bc * ca / (2.0 * np.maximum(cross, 1e-12)), np.inf)
    assert radius.min() >= 14.5


def test_spawn_sits_on_route_start_heading_along_it(town):
    x, y, z, h = town.spawns[0]
    np.testing.assert_allclose([x, y, z], town.route[0])
    d = town.route[1, :2] - town.route[0, :2]
    assert h == pytest.approx(np.arctan2(d[1], d[0]))


def test_town_has_crossing_t_junction_and_dead_end_on_the_map(town, roads):
    graph = road_graph(roads)
    deg = graph.degree
    assert {1, 3, 4} <= set(deg.tolist())
    loop = LineString(np.vstack([town.route[:, :2], town.route[:1, :2]]))
    on_route = {int(d) for p, d in zip(graph.nodes, deg) if loop.distance(Point(p)) < 1.0}
    assert {3, 4} <= on_route  # the route drives through a crossing and past a T


def test_wall_grid_lists_every_wall_crossing_a_cell(town):
    grid = town.wall_grid
    rng = np.random.default_rng(7)
    xmin, ymin, xmax, ymax = town.bounds
    lines = [LineString([w[0:2], w[2:4]]) for w in town.walls]
    for x, y in rng.uniform([xmin, ymin], [xmax, ymax], size=(60, 2)):
        ix, iy = grid.cell_of(x, y)
        x0, y0 = grid.origin[0] + ix * grid.cell_m, grid.origin[1] + iy * grid.cell_m
        cell = box(x0, y0, x0 + grid.cell_m, y0 + grid.cell_m)
        loose = cell.buffer(1e-6, join_style="mitre")
        brute = {n for n, ln in enumerate(lines) if ln.intersects(cell)}
        listed = set(grid.items_in(ix, iy).tolist())
        assert brute <= listed  # no missing wall
        assert all(lines[n].intersects(loose) for n in listed)  # no wall far from the cell


def test_surface_z_is_zero_on_road_and_none_off_road(town):
    for x, y, _ in town.route[::7]:
        assert town.surface_z(x, y) == 0.0
    assert town.surface_z(60.0, 100.0) is None  # inside the west block
    assert town.surface_z(250.0, 150.0) is None  # inside the north-east block
    assert town.surface_z(-500.0, -500.0) is None


def test_draw_scenario_writes_a_png(town, tmp_path):
    out = draw_scenario(town, tmp_path / "town.png")
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


# ------------------------------------------------------------------ store and cache


def test_cache_round_trip_gives_identical_arrays(tmp_path, monkeypatch, town):
    monkeypatch.setenv("TAICHI_ADS_CACHE", str(tmp_path))
    first = store.load_scenario("town")
    entries = list(tmp_path.glob("*.npz"))
    assert len(entries) == 1
    second = store.load_scenario("town")
    for s in (first, second):
        for k in ("walls", "vertices", "faces", "route", "spawns"):
            assert np.array_equal(getattr(s, k), getattr(town, k)), k
        assert s.route_closed == town.route_closed and s.metadata == town.metadata


def test_corrupt_cache_entry_is_rebuilt(tmp_path, monkeypatch, town):
    monkeypatch.setenv("TAICHI_ADS_CACHE", str(tmp_path))
    store.load_scenario("town")
    (entry,) = tmp_path.glob("*.npz")
    entry.write_bytes(b"not an npz")
    again = store.load_scenario("town")
    assert np.array_equal(again.walls, town.walls)
    assert store.Scenario.from_npz_bytes(entry.read_bytes()).name == "town"


def test_cache_dir_follows_environment(monkeypatch, tmp_path):
    monkeypatch.delenv("TAICHI_ADS_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert store.cache_dir() == tmp_path / "taichi-ads"
    monkeypatch.setenv("TAICHI_ADS_CACHE", str(tmp_path / "own"))
    assert store.cache_dir() == tmp_path / "own"


def test_missing_scenario_lists_available_names():
    assert "town" in store.list_scenarios()
    with pytest.raises(ScenarioError) as err:
        store.load_scenario("atlantis", use_cache=False)
    assert "atlantis" in str(err.value) and "town" in str(err.value)


BAD_FILES = {
    "bad road key": (
        "roads:\n  - {name: a, width_m: 8, widht_m: 8, points: [[0, 0], [100, 0]]}\n"
        "route: {roads: [a], closed: false}\n",
        "roads[0].widht_m",
    ),
    "missing roads": ("name: x\nroute: {points: [[0, 0], [10, 0]], closed: false}\n", "roads"),
    "unknown top key": ("roads: []\nroute: {closed: true}\nwaypoints: 3\n", "waypoints"),
    "bad width": (
        "roads:\n  - {name: a, width_m: 0.1, points: [[0, 0], [100, 0]]}\nroute: {roads: [a], closed: false}\n",
        "roads[0].width_m",
    ),
    "unknown route road": (
        "roads:\n  - {name: a, width_m: 8, points: [[0, 0], [100, 0]]}\nroute: {roads: [b], closed: false}\n",
        "route.roads[0]",
    ),
    "radii do not fit": (
        "roads:\n  - {name: a, width_m: 8, points: [[0, 0], [10, 0, 30], [10, 10]]}\n"
        "route: {roads: [a], closed: false}\n",
        "roads[0].points[0]",
    ),
    "unknown kind": ("kind: lidar\nroads: []\nroute: {closed: true}\n", "kind"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_malformed_file_names_file_and_key(case, tmp_path):
    text, key = BAD_FILES[case]
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as err:
        store.load_scenario(str(path), use_cache=False)
    line = err.value.line()
    assert str(path) in line and f"'{key}'" in line and "\n" not in line


def test_small_hand_made_route_file_builds(tmp_path):
    path = tmp_path / "square.yaml"
    path.write_text(
        "name: square\nroads:\n  - name: loop\n    width_m: 8\n"
        "    points: [[50, 0], [100, 0, 20], [100, 100, 20], [0, 100, 20], [0, 0, 20], [50, 0]]\n"
        "route: {roads: [loop], closed: true}\nspawn: {x: 50, y: 0, heading_deg: 0}\n"
    )
    s = store.load_scenario(str(path), use_cache=False)
    assert s.name == "square" and s.route_closed
    np.testing.assert_allclose(s.spawns, [[50, 0, 0, 0]])
    assert s.route_length_m == pytest.approx(400 - 4 * (40 - np.pi * 10), rel=5e-3)  # chords cut arcs
    assert len(s.walls) > 0 and s.metadata["n_dead_ends"] == 0  # the loop's two ends butt seamlessly
    holes = drivable_area(read_roads(path)).interiors
    assert len(holes) == 1


# ---------------------------------------------------------------- the junction route over the town's roads


def _signed_turns_deg(route: np.ndarray, span_m: float = 20.0) -> np.ndarray:
    """Heading change between the chords span_m behind and ahead of each waypoint of a loop."""
    pts = route[:, :2]
    step = np.linalg.norm(np.diff(np.vstack([pts, pts[:1]]), axis=0), axis=1).mean()
    k = max(1, int(round(span_m / step)))
    back, ahead = pts - np.roll(pts, k, axis=0), np.roll(pts, -k, axis=0) - pts
    d = np.arctan2(ahead[:, 1], ahead[:, 0]) - np.arctan2(back[:, 1], back[:, 0])
    return np.degrees((d + np.pi) % (2 * np.pi) - np.pi)


def test_town_junctions_drives_the_towns_roads_turning_both_ways_at_junctions(town, area):
    tj = store.load_scenario("town_junctions")
    assert np.array_equal(tj.walls, town.walls) and np.array_equal(tj.faces, town.faces)
    assert tj.route_closed and 700 < tj.route_length_m < 900
    for p in tj.route[:, :2]:
        assert area.buffer(-2.0).contains(Point(p))  # the route stays on the road, clear of kerbs
    turns = _signed_turns_deg(tj.route)
    # where the route turns by more than 60 degrees: 4 junctions (3 left, 1 right) plus Mill Road's
    # two corners, all of them left on this counter-clockwise loop except Church Street -> School Lane
    corners = [(tj.route[i, :2], t) for i, t in enumerate(turns) if abs(t) > 60]
    right = [p for p, t in corners if t < 0]
    assert right and all(np.linalg.norm(p - (120, 80)) < 15 for p in right)
    assert any(np.linalg.norm(p - (120, 0)) < 15 for p, t in corners if t > 0)  # left at the crossing
    assert any(np.linalg.norm(p - (220, 80)) < 15 for p, t in corners if t > 0)
    assert any(np.linalg.norm(p - (180, 210)) < 15 for p, t in corners if t > 0)
    assert abs(_signed_turns_deg(town.route)).max() < 100 and min(_signed_turns_deg(town.route)) > -30


def test_roads_from_refuses_roads_too_and_a_missing_file(tmp_path):
    base = "kind: roads\nroute: {points: [[0, 0], [10, 0]], closed: false}\nspawn: auto\n"
    (tmp_path / "a.yaml").write_text(base + "roads_from: nowhere.yaml\n")
    with pytest.raises(ScenarioError, match="no such file"):
        store.build_scenario_file(tmp_path / "a.yaml")
    (tmp_path / "b.yaml").write_text(
        base + f"roads_from: {store.SCENARIO_DIR / 'town.yaml'}\n"
        "roads: [{name: x, width_m: 8, points: [[0, 0], [10, 0]]}]\n"
    )
    with pytest.raises(ScenarioError, match="not both"):
        store.build_scenario_file(tmp_path / "b.yaml")


def test_a_route_shorter_than_the_car_is_refused_naming_the_scenario(tmp_path):
    path = tmp_path / "stub.yaml"
    path.write_text(
        "name: stub\nroads:\n  - name: stub\n    width_m: 8\n    points: [[0, 0], [3, 0]]\n"
        "route: {roads: [stub], closed: false}\nspawn: {x: 0, y: 0, heading_deg: 0}\n"
    )
    assert store.load_scenario(str(path), use_cache=False, car_length_m=2.5).route_length_m == pytest.approx(3.0)
    with pytest.raises(
        ScenarioError,
        match=r"scenario 'stub': its route is 3.00 m long, shorter than the car "
        r"\(vehicle.length_m 4.5 m\)",
    ) as err:
        store.load_scenario(str(path), use_cache=False, car_length_m=4.5)
    assert str(path) in err.value.line() and "\n" not in err.value.line()


def test_run_on_a_route_shorter_than_the_car_exits_2_in_one_line(tmp_path, capsys):
    from taichi_ads.cli import main

    path = tmp_path / "stub.yaml"
    path.write_text(
        "name: stub\nroads:\n  - name: stub\n    width_m: 8\n    points: [[0, 0], [3, 0]]\n"
        "route: {roads: [stub], closed: false}\nspawn: {x: 0, y: 0, heading_deg: 0}\n"
    )
    code = main(["run", "--set", f"scenario={path}", "--out", str(tmp_path / "r"), "--quiet"])
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and "shorter than the car" in lines[0] and "stub" in lines[0]
    assert not (tmp_path / "r").exists()


def test_the_digest_names_what_the_simulator_reads(town):
    """Equal arrays give one digest (a process shares their uploaded track); any array, the loop flag or
    the cell size changed gives another; name and metadata are not simulated and do not count."""
    import dataclasses

    same = dataclasses.replace(town, name="other name", metadata={"note": 1})
    assert same.digest == town.digest
    walls = town.walls.copy()
    walls[0, 0] += 0.001
    changed = [
        dataclasses.replace(town, walls=walls),
        dataclasses.replace(town, route_closed=not town.route_closed),
        dataclasses.replace(town, cell_m=town.cell_m * 2),
        dataclasses.replace(town, spawns=town.spawns[:, [1, 0, 2, 3]]),
    ]
    assert len({town.digest, *(c.digest for c in changed)}) == 1 + len(changed)
