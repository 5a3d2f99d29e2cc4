"""The city builder and routing on hand-made RoadMaps: levels, walls, stacked surfaces, routes.

Maps are synthetic ways in metres, so every expected answer can be worked out by hand: a grid of
streets, a tagged bridge over a street, an untagged motorway over a street with an exit link, and
a dead end. Geometry is checked against shapely; one test casts rays through TrackFields.
"""

from __future__ import annotations

import numpy as np
import pytest
import shapely
import taichi as ti
from shapely.geometry import LineString, Point

from taichi_ads.errors import ScenarioError
from taichi_ads.scenario.corners import CORNER_RADIUS_M
from taichi_ads.scenario.city import LevelSurface, buffer_ways, build_city, city_parts
from taichi_ads.scenario.draw import draw_scenario
from taichi_ads.scenario.roads import RoadMap, Way
from taichi_ads.scenario.explore import auto_spawn, explore_route
from taichi_ads.scenario.routing import WayIndex, route_via
from taichi_ads.sim.track import TrackFields

RAY_DZ_M = 0.5  # sensors cast at car z + 0.5 m (sim.sensors)


class MapMaker:
    """Ways from point lists; equal points share an OSM node id, as at a mapped junction."""

    def __init__(self):
        self.ids: dict = {}
        self.ways: list[Way] = []

    def way(self, pts, width_m=8.0, highway="residential", layer=0, bridge=False, name=None):
        pts = np.asarray(pts, dtype=np.float64)
        ids = np.array([self.ids.setdefault((round(x, 3), round(y, 3)), len(self.ids) + 1) for x, y in pts])
        self.ways.append(
            Way(
                len(self.ways) + 1,
                name or f"road {len(self.ways) + 1}",
                highway,
                ids,
                pts,
                float(width_m),
                "class_default",
                layer,
                bridge,
                False,
                False,
            )
        )

    def roadmap(self) -> RoadMap:
        return RoadMap("synthetic.osm", 32.87, -117.21, self.ways)


def grid_map(n=4, step=100.0) -> RoadMap:
    """n x n junctions 100 m apart, one way per block edge, plus a 40 m dead end."""
    m = MapMaker()
    for i in range(n):
        for j in range(n - 1):
            m.way([(i * step, j * step), (i * step, (j + 1) * step)], name=f"avenue {i}")
            m.way([(j * step, i * step), ((j + 1) * step, i * step)], name=f"street {i}")
    m.way([(step, step), (step + 40.0, step + 40.0)], width_m=6.0, name="dead end")
    return m.roadmap()


def overpass_map() -> RoadMap:
    """Main Street along y = 0; Bridge Road along x = 0, its layer-1 span over y in [-100, 100]."""
    m = MapMaker()
    m.way([(-150, 0), (-50, 0), (50, 0), (150, 0)], name="Main Street")
    m.way([(0, -250), (0, -100)], 10.0, "primary", name="Bridge Road")
    m.way([(0, -100), (0, -40), (0, 40), (0, 100)], 10.0, "primary", layer=1, bridge=True, name="Bridge Road")
    m.way([(0, 100), (0, 250)], 10.0, "primary", name="Bridge Road")
    return m.roadmap()


def motorway_map() -> RoadMap:
    """Untagged I-5 along y = 0 over Genesee Avenue (x = 0, no shared node); an exit link leaves
    I-5 at x = 100 and ends on Frontage Road."""
    m = MapMaker()
    m.way([(-400, 0), (-150, 0)], 14.0, "motorway", name="I-5")
    m.way([(-150, 0), (-60, 0), (60, 0), (100, 0), (150, 0)], 14.0, "motorway", name="I-5")
    m.way([(150, 0), (400, 0)], 14.0, "motorway", name="I-5")
    m.way([(0, -200), (0, -80), (0, 80), (0, 200)], name="Genesee Avenue")
    m.way([(100, 0), (160, 40), (220, 80), (260, 120)], 6.0, "motorway_link", name="exit 1")
    m.way([(150, 120), (260, 120), (350, 120)], name="Frontage Road")
    return m.roadmap()


MAPS = {"grid": grid_map, "overpass": overpass_map, "motorway": motorway_map}
ROUTES = {"grid": ("explore",), "overpass": ("via", [(0, -200), (0, 200)]), "motorway": ("via", [(-300, 0), (300, 0)])}


@pytest.fixture(scope="module")
def built():
    """name -> (scenario, (index, levels, heights, {level: (clean area, raw union)}))."""
    return {k: (build_city(f(), name=k, route=ROUTES[k]), city_parts(f())) for k, f in MAPS.items()}


def surface_zs(sc, x, y) -> list[float]:
    """Heights of every surface triangle over (x, y): several where roads are stacked."""
    tri = sc.vertices[sc.faces]
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    d = (b[:, 1] - c[:, 1]) * (a[:, 0] - c[:, 0]) + (c[:, 0] - b[:, 0]) * (a[:, 1] - c[:, 1])
    ok = np.abs(d) > 1e-12
    l1 = ((b[:, 1] - c[:, 1]) * (x - c[:, 0]) + (c[:, 0] - b[:, 0]) * (y - c[:, 1])) / np.where(ok, d, 1)
    l2 = ((c[:, 1] - a[:, 1]) * (x - c[:, 0]) + (a[:, 0] - c[:, 0]) * (y - c[:, 1])) / np.where(ok, d, 1)
    l3 = 1 - l1 - l2
    inside = ok & (np.minimum(np.minimum(l1, l2), l3) >= -1e-9)
    return sorted(float(z) for z in (l1 * a[:, 2] + l2 * b[:, 2] + l3 * c[:, 2])[inside])


def walls_crossing(sc, line: LineString, z: float) -> np.ndarray:
    """Walls that cross a line and whose z range holds z (what a ray at height z would hit)."""
    segs = shapely.linestrings(sc.walls[:, :4].reshape(-1, 2, 2))
    hit = shapely.intersects(segs, line) & (sc.walls[:, 4] <= z) & (z <= sc.walls[:, 5])
    return sc.walls[hit]


# ------------------------------------------------------------------ validity


@pytest.mark.parametrize("name", sorted(MAPS))
def test_every_wall_lies_on_its_levels_boundary_and_holds_its_road_height(built, name):
    sc, (index, levels, heights, areas) = built[name]
    ends = np.vstack([sc.walls[:, :2], sc.walls[:, 2:4], 0.5 * (sc.walls[:, :2] + sc.walls[:, 2:4])])
    pts = shapely.points(ends)
    n = len(sc.walls)
    on_level = {}
    for lv, (clean, raw) in areas.items():
        d = shapely.distance(clean.boundary, pts).reshape(3, n).max(axis=0)
        on_level[lv] = d < 1e-6
        # the cleaned boundary only trims union artefacts: within clean + simplify of the raw one
        d_raw = shapely.distance(raw.boundary, pts).reshape(3, n).max(axis=0)
        assert np.all(d_raw[on_level[lv]] < 0.1)
    assert np.all(np.any(list(on_level.values()), axis=0)), "a wall off every level's boundary"
    mids = 0.5 * (sc.walls[:, :2] + sc.walls[:, 2:4])
    lengths = np.hypot(*(sc.walls[:, 2:4] - sc.walls[:, :2]).T)
    assert lengths.max() <= 5.0 + 1e-9
    for lv, mask in on_level.items():
        z = LevelSurface(index, heights, np.flatnonzero(levels.level == lv)).z_at(mids[mask])
        w = sc.walls[mask]
        assert np.all((w[:, 4] <= z + RAY_DZ_M) & (z + RAY_DZ_M <= w[:, 5]))


@pytest.mark.parametrize("name", sorted(MAPS))
def test_drivable_area_equals_union_of_buffered_ways(built, name):
    sc, (index, levels, heights, areas) = built[name]
    drivable = shapely.union_all([clean for clean, _ in areas.values()])
    every = shapely.union_all(buffer_ways(index, range(len(index.ways))))
    assert drivable.symmetric_difference(every).area < 0.01 * every.area
    tri = sc.vertices[sc.faces][:, :, :2]
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    tri_area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]).sum()
    assert tri_area == pytest.approx(sum(c.area for c, _ in areas.values()), rel=5e-3)
    assert sc.metadata["credits"] == "© OpenStreetMap contributors"
    assert sc.metadata["width_rules"] == {"class_default": len(index.ways)}
    assert sc.metadata["road_km"] == pytest.approx(sum(ln.length for ln in index.lines) / 1000.0)


# ------------------------------------------------------------------ grade separation


def test_untagged_motorway_over_street_is_lifted_and_ramps_to_its_neighbours(built):
    sc, (index, levels, heights, _) = built["motorway"]
    names = [(w.name, int(lv), bool(up)) for w, lv, up in zip(index.ways, levels.level, levels.lifted)]
    assert names[1] == ("I-5", 1, True)  # the span over Genesee Avenue
    assert all(lv == 0 for n, lv, _ in names if n != "I-5" or (n, lv, True) != names[1])
    span = heights.z[1]
    assert span[0] == 0.0 and span[-1] == 0.0 and span.max() == 6.0  # ramps at the shared nodes
    assert heights(1, [150.0])[0] == 6.0  # full height over the crossing
    # the exit link starts at I-5's real height where it leaves it, and ends on the ground
    assert heights(4, [0.0])[0] == pytest.approx(heights(1, [250.0])[0])
    assert heights(4, [index.s_nodes[4][-1]])[0] == 0.0


@pytest.mark.parametrize(
    "name, deck_xy, street_line",
    [
        ("overpass", (0.0, 0.0), ((-150, 0), (150, 0))),
        ("motorway", (0.0, 0.0), ((0, -200), (0, 200))),
    ],
)
def test_crossing_has_two_stacked_surfaces(built, name, deck_xy, street_line):
    sc = built[name][0]
    zs = surface_zs(sc, *deck_xy)
    assert min(zs) == pytest.approx(0.0, abs=1e-9) and max(zs) == pytest.approx(6.0, abs=1e-6)
    for x, y in np.linspace(*street_line, 9):  # the street below keeps its ground surface
        assert surface_zs(sc, x, y)[0] == pytest.approx(0.0, abs=1e-9)


def test_walls_of_each_level_are_invisible_from_the_other_at_the_crossing(built):
    sc, (index, levels, heights, areas) = built["overpass"]
    w = sc.walls
    in_crossing = (np.abs(w[:, [0, 2]]).max(1) <= 6.0) & (np.abs(w[:, [1, 3]]).max(1) <= 5.0)
    street = in_crossing & (np.abs(np.abs(w[:, [1, 3]]) - 4.0).max(1) < 1e-6)  # kerbs y = +-4
    on_bridge = in_crossing & (np.abs(np.abs(w[:, [0, 2]]) - 5.0).max(1) < 1e-6)  # kerbs x = +-5
    assert street.any() and on_bridge.any()
    assert np.all(sc.walls[street, 5] < 6.0 + RAY_DZ_M)  # the deck's rays pass over the street's kerbs
    assert np.all(sc.walls[on_bridge, 4] > 0.0 + RAY_DZ_M)  # the street's rays pass under the deck's
    assert len(walls_crossing(sc, LineString([(0, -30), (0, 30)]), 6.0 + RAY_DZ_M)) == 0
    assert len(walls_crossing(sc, LineString([(-30, 0), (30, 0)]), 0.0 + RAY_DZ_M)) == 0


@pytest.mark.parametrize(
    "name, along",
    [
        ("overpass", ((0.0, -115.0), (0.0, -85.0))),  # street -> bridge ramp, end to end
        ("overpass", ((0.0, 85.0), (0.0, 115.0))),
        ("motorway", ((100.0, 0.0), (125.0, 16.67))),  # exit link leaving the ramped I-5 sideways
        ("motorway", ((-165.0, 0.0), (-135.0, 0.0))),  # I-5 ground -> I-5 span
    ],
)
def test_ramp_joins_its_road_without_a_wall_across_the_joint(built, name, along):
    sc = built[name][0]
    for t in np.linspace(0.0, 1.0, 11):  # short probes across the joint at the local road height
        p = (1 - t) * np.asarray(along[0]) + t * np.asarray(along[1])
        q = p + 0.1 * (np.asarray(along[1]) - np.asarray(along[0]))
        for z in surface_zs(sc, *p):
            assert len(walls_crossing(sc, LineString([p, q]), z + RAY_DZ_M)) == 0, (p, z)
    z_along = [surface_zs(sc, *p) for p in np.linspace(*along, 7)]
    assert all(zs for zs in z_along)  # surface all the way


@ti.data_oriented
class RayProbe:
    """Casts a few rays through one TrackFields (track.ray_distance)."""

    def __init__(self, track: TrackFields, n: int = 8):
        self.track = track
        self.rays = ti.field(ti.f32, shape=(n, 6))  # (n, 6) ox, oy, dx, dy [m, unit], length, z [m]
        self.out = ti.field(ti.f32, shape=n)  # (n,) hit distance [m]

    @ti.kernel
    def _cast(self):
        for r in range(self.out.shape[0]):
            self.out[r] = self.track.ray_distance(
                self.rays[r, 0], self.rays[r, 1], self.rays[r, 2], self.rays[r, 3], self.rays[r, 4], self.rays[r, 5]
            )

    def cast(self, rays) -> np.ndarray:
        buf = np.zeros(self.rays.shape, np.float32)
        buf[: len(rays)] = rays
        self.rays.from_numpy(buf)
        self._cast()
        return self.out.to_numpy()[: len(rays)]


@pytest.mark.parametrize("name", ["overpass", "motorway"])
def test_simulator_rays_see_only_their_own_level(built, name):
    sc = built[name][0]
    probe = RayProbe(TrackFields(sc))
    deck_dir, street_dir = ((0, 1), (1, 0)) if name == "overpass" else ((1, 0), (0, 1))
    deck_half, street_half = (5.0, 4.0) if name == "overpass" else (7.0, 4.0)
    sx, sy = -np.asarray(deck_dir) * 20.0  # on the deck, 20 m before the crossing
    tx, ty = -np.asarray(street_dir) * 20.0  # on the street, 20 m before it
    got = probe.cast(
        [
            [sx, sy, *deck_dir, 40.0, 6.0 + RAY_DZ_M],  # along the deck over the street: clear
            [tx, ty, *street_dir, 40.0, 0.0 + RAY_DZ_M],  # along the street under the deck: clear
            [0.0, 0.0, *street_dir, 40.0, 6.0 + RAY_DZ_M],  # across the deck: its own kerb
            [0.0, 0.0, *deck_dir, 40.0, 0.0 + RAY_DZ_M],  # across the street: its own kerb
        ]
    )
    np.testing.assert_allclose(got, [40.0, 40.0, deck_half, street_half], atol=1e-3)


# ------------------------------------------------------------------ routes and spawns


def test_via_route_joins_points_in_a_closed_loop_inside_the_area():
    rm = grid_map()
    via = [(0, 0), (300, 0), (300, 300), (0, 300), (0, 0)]
    rt = route_via(rm, via, spacing_m=10.0)
    r = CORNER_RADIUS_M  # each corner is an arc: 2 r of straight less, a quarter circle more
    assert rt.closed and rt.length_m == pytest.approx(1200.0 - 8 * r + 2 * np.pi * r, abs=0.5)
    wp = rt.waypoints[:, :2]
    gaps = np.linalg.norm(np.diff(np.vstack([wp, wp[:1]]), axis=0), axis=1)
    assert gaps.max() <= 10.0 + 1e-9 and np.median(gaps) == pytest.approx(10.0, rel=0.05)
    route_line = LineString(np.vstack([wp, wp[:1]]))
    # the arc passes inside each corner, r (sqrt 2 - 1) from it (resampled chords within 0.1 m)
    assert all(abs(route_line.distance(Point(p)) - r * (np.sqrt(2) - 1)) < 0.12 for p in via)
    index, _, _, areas = city_parts(rm)
    area = shapely.union_all([c for c, _ in areas.values()])
    assert shapely.contains_xy(area, wp[:, 0], wp[:, 1]).all()


def test_open_via_route_ends_on_its_last_via_point_and_follows_the_roads():
    rt = route_via(grid_map(), [(0, 50), (250, 200)], spacing_m=7.0)
    assert not rt.closed
    np.testing.assert_allclose(rt.waypoints[0, :2], [0, 50], atol=1e-9)
    np.testing.assert_allclose(rt.waypoints[-1, :2], [250, 200], atol=1e-9)
    # Manhattan distance on the grid; waypoint chords cut the three corners a little
    assert 390.0 < rt.length_m <= 400.0


def test_via_route_climbs_the_bridge_and_never_turns_onto_the_street_below(built):
    sc = built["overpass"][0]
    assert sc.route_length_m == pytest.approx(400.0)
    np.testing.assert_allclose(sc.route[:, 0], 0.0)  # straight over: never onto Main Street
    z_mid = sc.route[np.argmin(np.abs(sc.route[:, 1])), 2]
    assert z_mid == pytest.approx(6.0)
    for x, y, z in sc.route:
        zs = surface_zs(sc, x, y)
        # on one of the surfaces under it: 5 m triangles bend a ramp's kink by < 0.1 m
        assert min(abs(z - s) for s in zs) < 0.1


def test_via_point_60_m_from_any_road_names_the_point_and_the_road():
    with pytest.raises(ScenarioError) as err:
        route_via(grid_map(), [(0, 0), (150, 360)])
    msg = err.value.line()
    assert "via point 1" in msg and "street 3" in msg and "60 m" in msg and "synthetic.osm" in msg


def test_unconnected_via_points_name_both_points():
    with pytest.raises(ScenarioError, match="via point 0 to via point 1"):
        route_via(motorway_map(), [(0, -150), (-300, 0)])  # Genesee never meets I-5


def test_explore_on_a_grid_returns_a_loop():
    rt = explore_route(grid_map())
    assert rt.closed and 950.0 <= rt.length_m <= 3000.0  # a loop of about 1 km, its corners rounded
    wp = rt.waypoints[:, :2]
    index = WayIndex(grid_map())
    off = np.array([index.nearest(p)[1] for p in wp])
    assert np.median(off) < 1e-6  # on the centre-lines, but in the corners' arcs (r (sqrt 2 - 1) in at most)
    assert off.max() < CORNER_RADIUS_M * (np.sqrt(2) - 1) + 1e-6
    assert len({(round(x), round(y)) for x, y in wp}) == len(wp)  # simple: no point visited twice


def test_explore_without_loops_returns_the_longest_path():
    from taichi_ads.scenario.routing import DEAD_END_TRIM_M

    rt = explore_route(overpass_map())
    # 500 m between two dead ends, each end stopping short of the road's end cap
    assert not rt.closed and rt.length_m == pytest.approx(500.0 - 2 * DEAD_END_TRIM_M)


def test_auto_spawn_sits_on_the_widest_road_heading_along_it():
    rm = motorway_map()
    x, y, z, heading = auto_spawn(rm)[0]
    assert y == pytest.approx(0.0) and abs(np.sin(heading)) < 1e-9  # on I-5 (14 m), along it
    sc = build_city(rm, name="m", route=("via", [(-300, 0), (300, 0)]))
    x, y, z, heading = sc.spawns[0]
    assert abs(y) < 1e-9 and abs(x) <= 10.0 and z == pytest.approx(6.0) and np.cos(heading) > 0.99


def test_spawn_far_from_roads_is_an_error():
    with pytest.raises(ScenarioError, match="spawn .* 60 m from the nearest road"):
        build_city(grid_map(), name="g", spawn=(150.0, 360.0, 0.0))


def test_draw_city_writes_a_png(built, tmp_path):
    out = draw_scenario(built["motorway"][0], tmp_path / "motorway.png")
    assert out.stat().st_size > 10_000


def test_a_sloped_levels_cells_follow_its_ways_not_its_bounding_box(tmp_path):
    """Two short streets 20 km apart: the cells are the few near them (the whole box would be 16 M),
    and every cell that meets a street's footprint is among them."""
    import shapely as _shapely

    from taichi_ads.scenario.city import LevelSurface, WayHeights, way_levels
    from taichi_ads.scenario.osm import read_osm
    from taichi_ads.scenario.routing import WayIndex
    from tests.scenario.test_osm import osm_xml, write

    nodes = {1: (27.95, -82.46), 2: (27.95, -82.459), 3: (28.13, -82.26), 4: (28.13, -82.259)}
    path = write(
        tmp_path, "far.osm", osm_xml(nodes, [(1, [1, 2], {"highway": "primary"}), (2, [3, 4], {"highway": "primary"})])
    )
    index = WayIndex(read_osm(path))
    levels = way_levels(index)
    surface = LevelSurface(index, WayHeights(index, levels), np.arange(2))
    x0, y0, x1, y1 = _shapely.union_all(index.lines).bounds
    cell = 5.0
    ox, oy = np.floor(x0 / cell) * cell - 20, np.floor(y0 / cell) * cell - 20
    nx, ny = int((x1 - ox) / cell) + 5, int((y1 - oy) / cell) + 5
    ids = surface.cells((ox, oy), cell, (ny, nx))
    assert nx * ny > 10_000_000 and len(ids) < 2_000
    foot = _shapely.union_all([ln.buffer(0.5 * w.width_m) for ln, w in zip(index.lines, index.ways)])
    for part in _shapely.get_parts(foot):  # the cells of each footprint's own box, tested exactly
        bx0, by0, bx1, by1 = part.bounds
        kx = np.arange(int((bx0 - ox) // cell) - 1, int((bx1 - ox) // cell) + 2)
        ky = np.arange(int((by0 - oy) // cell) - 1, int((by1 - oy) // cell) + 2)
        gx, gy = np.meshgrid(kx, ky)
        boxes = _shapely.box(ox + gx * cell, oy + gy * cell, ox + gx * cell + cell, oy + gy * cell + cell)
        hit = _shapely.intersects(part, boxes.ravel())
        assert set((gy.ravel() * nx + gx.ravel())[hit].tolist()) <= set(ids.tolist())


@pytest.mark.parametrize("name", sorted(MAPS))
def test_heights_skip_the_nearest_way_search_only_where_it_would_find_a_flat_way(built, name):
    """Points over each level's area, 2 m apart: z_at (the search only near sloped ways) equals
    the nearest-way search at every point; on the maps with ramps both paths are taken."""
    _, (index, levels, heights, areas) = built[name]
    taken = set()
    for lv, (clean, _) in areas.items():
        surface = LevelSurface(index, heights, np.flatnonzero(levels.level == lv))
        x0, y0, x1, y1 = clean.bounds
        gx, gy = np.meshgrid(np.arange(x0, x1, 2.0), np.arange(y0, y1, 2.0))
        pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
        pts = pts[shapely.contains_xy(clean, pts[:, 0], pts[:, 1])]
        assert np.array_equal(surface.z_at(pts), surface._nearest_way_z(pts))
        searched = surface._searched(pts)
        taken |= set(searched.tolist())
    assert taken == ({False} if name == "grid" else {True, False})
