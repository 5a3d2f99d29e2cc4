"""The real extracts in ../shared/osm as scenarios: valid builds, the shipped cities, fetch, bad input.

These need the shared OSM files: they skip with a reason on a user's clone and fail in CI
(TAICHI_ADS_REQUIRE_SHARED=1) when the files are missing.
"""

import shutil
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import LineString, Point
from shapely.ops import unary_union

from taichi_ads import config
from taichi_ads.cli import main
from taichi_ads.files import records
from taichi_ads.files.rundir import RunDir
from taichi_ads.run.evolve import evolve
from taichi_ads.scenario import store
from taichi_ads.scenario.city import buffer_ways, city_parts
from taichi_ads.scenario.osm import read_osm
from taichi_ads.scenario.routing import WayIndex

from ..conftest import osm_dir
from .test_fetch import extract, serve  # noqa: F401  (fixtures: the loopback Overpass stand-in)

EXTRACTS = [
    "tampa_heights.osm",
    "san_diego_utc.osm",
    "austin_downtown.osm",
    "greenville_downtown.osm",
    "tampa_ybor_arterials.osm.gz",
]


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch, shared_osm_dir):
    monkeypatch.setenv("TAICHI_ADS_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("TAICHI_ADS_OSM_DIR", str(shared_osm_dir))


@pytest.fixture(scope="module")
def built():
    """Each extract built once as a bare-file scenario (auto spawn, explored route)."""
    folder = osm_dir()
    return {name: store.build_scenario_file(folder / name) for name in EXTRACTS}


def buffered_union(roadmap):
    return unary_union(list(buffer_ways(WayIndex(roadmap), range(len(roadmap.ways)))))


@pytest.mark.parametrize("name", EXTRACTS)
@pytest.mark.slow
def test_every_wall_lies_on_the_union_of_the_buffered_ways(built, name):
    """On the boundary of the union of the buffered ways of one level (a bridge's kerbs lie inside
    the plan-view union of everything, but on the boundary of its own level's union)."""
    scenario = built[name]
    roadmap = read_osm(osm_dir() / name)
    index, levels, _, _ = city_parts(roadmap, 6.0, 80.0)
    boundaries = [
        unary_union(list(buffer_ways(index, np.flatnonzero(levels.level == lv)))).boundary
        for lv in sorted(set(levels.level.tolist()))
    ]
    walls = scenario.walls
    mids = [Point((w[0] + w[2]) / 2, (w[1] + w[3]) / 2) for w in walls]
    # cleaning seals notches and slivers of 0.05 m, which moves acute corners by up to ~0.2 m
    far = [i for i, p in enumerate(mids) if min(b.distance(p) for b in boundaries) > 0.25]
    assert len(walls) > 100 and not far, f"{len(far)} walls off the boundary, e.g. {walls[far[:3]]}"


@pytest.mark.parametrize("name", EXTRACTS)
def test_drivable_area_equals_the_union_of_buffered_ways(built, name):
    scenario = built[name]
    roadmap = read_osm(osm_dir() / name)
    union = buffered_union(roadmap)
    _, _, _, areas = city_parts(roadmap, 6.0, 80.0)
    drivable = unary_union([clean for clean, _ in areas.values()])
    assert drivable.area == pytest.approx(union.area, rel=0.01)
    tri = scenario.vertices[scenario.faces][:, :, :2]
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    tri_area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]).sum()
    assert tri_area >= union.area * 0.99  # stacked levels may count twice, never less


@pytest.mark.parametrize("name", EXTRACTS)
def test_route_waypoints_lie_on_the_drivable_area(built, name):
    scenario = built[name]
    roadmap = read_osm(osm_dir() / name)
    union = buffered_union(roadmap).buffer(1e-6)
    assert len(scenario.route) >= 20 and scenario.route_length_m > 300
    outside = [p for p in scenario.route if not union.contains(Point(p[0], p[1]))]
    assert not outside


@pytest.mark.slow
def test_shipped_cities_build_with_their_via_routes():
    for name, lo, hi in (("tampa", 1800, 2500), ("san_diego", 1700, 2600)):
        scenario = store.load_scenario(name)
        assert scenario.route_closed and lo < scenario.route_length_m < hi, (name, scenario.route_length_m)
        assert scenario.metadata["credits"] == "© OpenStreetMap contributors"
        # both files spawn at their first via point, heading along the route
        start, heading = scenario.route[0], scenario.spawns[0, 3]
        assert np.linalg.norm(scenario.spawns[0, :2] - start[:2]) < 10.0
        d = scenario.route[2, :2] - start[:2]
        assert abs(np.angle(np.exp(1j * (heading - np.arctan2(d[1], d[0]))))) < np.radians(20)


@pytest.mark.slow
def test_second_build_comes_from_the_cache_and_a_new_extract_rebuilds(tmp_path, shared_osm_dir, monkeypatch):
    spec = tmp_path / "utc.yaml"
    shutil.copy(shared_osm_dir / "san_diego_utc.osm", tmp_path / "utc.osm")
    spec.write_text("name: utc\nkind: osm\nsource: utc.osm\nspawn: auto\nroute: explore\n")
    first = store.load_scenario(str(spec))
    entries = sorted((tmp_path / "cache").glob("scenario-utc-*.npz"))
    assert len(entries) == 1
    again = store.load_scenario(str(spec))
    assert np.array_equal(first.walls, again.walls)
    assert sorted((tmp_path / "cache").glob("scenario-utc-*.npz")) == entries  # a hit, no new entry
    text = (tmp_path / "utc.osm").read_text().replace("Genesee Avenue", "Genesee Av", 1)
    (tmp_path / "utc.osm").write_text(text)
    store.load_scenario(str(spec))
    assert len(list((tmp_path / "cache").glob("scenario-utc-*.npz"))) == 2  # the edit invalidated it


@pytest.mark.parametrize("name", EXTRACTS)
@pytest.mark.slow
def test_a_20_car_5_generation_run_completes(tmp_path, shared_osm_dir, name):
    cfg = config.resolve(
        {"scenario": str(shared_osm_dir / name), "population": 20, "generations": 5, "record_best": False}
    )
    out = tmp_path / "run"
    RunDir.create(out, cfg, out.name)
    summary = evolve(cfg, name, out)
    rows = records.read_history(out / "history.csv")
    assert summary["generations_done"] == 5 and len(rows) == 5
    assert all(np.isfinite(r["max_fitness"]) and r["car_steps"] > 0 for r in rows)


# ---------------------------------------------------------------- grade separation


def _lifted_crossings(name):
    """(upper way, lower way, crossing point, upper z, lower z) found in the data: ways at
    different heights that cross in the plane without a shared node."""
    roadmap = read_osm(osm_dir() / name)
    index, levels, heights, _ = city_parts(roadmap, 6.0, 80.0)
    out = []
    for a, pairs in enumerate(levels.crossings):
        for s_a, b in pairs:
            if b < a:
                continue
            p = index.lines[a].interpolate(s_a)
            za = float(heights(a, s_a)[0])
            zb = float(heights(b, index.lines[b].project(p))[0])
            if abs(za - zb) > 4.0:
                up, down = (a, b) if za > zb else (b, a)
                out.append((roadmap.ways[up], roadmap.ways[down], (p.x, p.y), max(za, zb), min(za, zb)))
    return out


@pytest.mark.parametrize("name", ["san_diego_utc.osm", "austin_downtown.osm"])
def test_rays_on_a_bridge_never_see_the_road_below_and_vice_versa(built, name):
    import taichi as ti

    from taichi_ads.sim.track import TrackFields

    crossings = _lifted_crossings(name)
    assert crossings, "the extract has grade-separated crossings"
    scenario = built[name]
    track = TrackFields(scenario)
    n = len(crossings)
    rays = np.zeros((2 * n, 5), np.float32)  # ox, oy, dx, dy, z
    for k, (up, down, p, z_up, z_down) in enumerate(crossings):
        for row, way, z in ((2 * k, up, z_up), (2 * k + 1, down, z_down)):
            line = LineString(way.xy)
            s = line.project(Point(p))
            a, b = line.interpolate(max(0.0, s - 1.0)), line.interpolate(min(line.length, s + 1.0))
            d = np.array([b.x - a.x, b.y - a.y])
            d /= np.linalg.norm(d)
            # start 12 m back along the way and look along it, across the other road
            rays[row] = [p[0] - 12 * d[0], p[1] - 12 * d[1], d[0], d[1], z + 0.5]
    inp = ti.field(ti.f32, shape=(2 * n, 5))
    out = ti.field(ti.f32, shape=2 * n)
    inp.from_numpy(rays)

    @ti.kernel
    def cast():
        for r in range(2 * n):
            out[r] = track.ray_distance(inp[r, 0], inp[r, 1], inp[r, 2], inp[r, 3], 24.0, inp[r, 4])

    cast()
    dist = out.to_numpy()
    # a ray along the deck (or along the street below) crosses the other road's kerbs at about
    # 12 m +- half its width; it must pass them: no hit before 12 m + half the other width
    for k, (up, down, p, z_up, z_down) in enumerate(crossings):
        assert dist[2 * k] > 12 + down.width_m / 2 - 0.5, (name, up.name, down.name, dist[2 * k])
        assert dist[2 * k + 1] > 12 + up.width_m / 2 - 0.5, (name, down.name, up.name, dist[2 * k + 1])


# ---------------------------------------------------------------- commands and bad input


@pytest.mark.slow
def test_scenario_show_draws_the_cities_with_roads_coloured_by_class(tmp_path, capsys):
    import matplotlib.colors as mcolors
    import matplotlib.image as mimage

    from taichi_ads.scenario.draw import CLASS_COLOURS

    def share_of(img, hex_colour):
        rgb = np.array(mcolors.to_rgb(hex_colour))
        return float((np.abs(img[:, :, :3] - rgb).max(axis=2) < 0.02).mean())

    for name, must in (("tampa", ["primary", "residential"]), ("san_diego", ["motorway", "trunk"])):
        out = tmp_path / f"{name}.png"
        assert main(["scenario", "show", name, "--out", str(out)]) == 0
        img = mimage.imread(out)
        for cls in must:
            assert share_of(img, CLASS_COLOURS[cls]) > 1e-4, (name, cls)


def test_scenario_list_says_where_the_data_is(capsys):
    assert main(["scenario", "list"]) == 0
    out = capsys.readouterr().out
    assert "tampa" in out and "present" in out and "pasadena" in out and "missing" in out


@pytest.fixture
def direct_http(monkeypatch):
    """The loopback server must be reached directly, never through a proxy from the environment."""
    for var in ("http_proxy", "https_proxy", "HTTP_PROXY", "HTTPS_PROXY"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("no_proxy", "127.0.0.1")


def test_fetch_bbox_against_a_loopback_server_then_run(tmp_path, shared_osm_dir, serve, direct_http, capsys):
    server = serve(["ok"])
    code = main(
        [
            "scenario",
            "fetch",
            "--bbox",
            "32.8548,-117.2361,32.8764,-117.2052",
            "--name",
            "utc_fetched",
            "--endpoint",
            server.endpoint,
        ]
    )
    assert code == 0, capsys.readouterr().err
    cache = tmp_path / "cache"
    assert (cache / "utc_fetched.osm").read_bytes() == (shared_osm_dir / "san_diego_utc.osm").read_bytes()
    assert (cache / "utc_fetched.yaml").is_file()
    scenario = store.load_scenario("utc_fetched")
    assert scenario.route_length_m > 300


@pytest.mark.parametrize(
    "name, taken",
    [("tampa", "name"), ("san_diego_utc", "extract file san_diego_utc.osm"), ("a b", "not a usable scenario name")],
)
def test_fetch_bbox_refuses_names_a_shipped_scenario_would_shadow(tmp_path, serve, direct_http, capsys, name, taken):
    server = serve(["ok"])
    code = main(
        [
            "scenario",
            "fetch",
            "--bbox",
            "32.8548,-117.2361,32.8764,-117.2052",
            "--name",
            name,
            "--endpoint",
            server.endpoint,
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--name" in err and taken in err, err
    assert server.requests == []  # refused before anything was downloaded
    assert not (tmp_path / "cache").exists() or not list((tmp_path / "cache").iterdir())


def build_error(tmp_path, capsys, name: str, yaml_text: str) -> tuple[str, Path]:
    """Build a scenario file that must fail: exit 2, one line naming the file, no traceback."""
    spec = tmp_path / f"{name}.yaml"
    spec.write_text(yaml_text)
    code = main(["scenario", "build", str(spec)])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err and str(spec) in err
    return err, spec


def test_via_point_far_from_any_road_names_it_and_the_road(tmp_path, shared_osm_dir, capsys):
    err, _ = build_error(
        tmp_path,
        capsys,
        "far",
        f"name: far\nkind: osm\nsource: {shared_osm_dir / 'san_diego_utc.osm'}\n"
        "route:\n  via: [[32.8724177, -117.2141305], [32.9000, -117.1000], [32.8724177, -117.2141305]]\n",
    )
    assert "via point 1" in err and "m from the nearest road" in err


def test_truncated_extract_is_one_line_and_leaves_no_cache_entry(tmp_path, shared_osm_dir, capsys):
    cut = tmp_path / "cut.osm"
    data = (shared_osm_dir / "austin_downtown.osm").read_bytes()
    cut.write_bytes(data[: len(data) // 3])
    code = main(["scenario", "build", str(cut)])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and str(cut) in err
    assert not list((tmp_path / "cache").glob("*")) if (tmp_path / "cache").exists() else True


def test_missing_extract_says_how_to_get_it(tmp_path, capsys):
    err, _ = build_error(tmp_path, capsys, "nowhere", "name: nowhere\nkind: osm\nsource: nowhere.osm\n")
    assert "scenario fetch nowhere" in err


@pytest.mark.slow
def test_default_config_learns_on_tampa(tmp_path):
    cfg, _ = config.load(config.DEFAULT_CONFIG, ["scenario=tampa", "generations=50", "record_best=false"])
    out = tmp_path / "tampa"
    RunDir.create(out, cfg, out.name)
    evolve(cfg, "tampa", out)
    rows = records.read_history(out / "history.csv")
    assert rows[0]["max_fitness"] > 0
    assert rows[-1]["max_fitness"] >= 2 * rows[0]["max_fitness"], (rows[0]["max_fitness"], rows[-1]["max_fitness"])


@pytest.mark.slow
def test_fetch_a_shipped_scenario_by_name_against_a_loopback_server(tmp_path, serve, direct_http, monkeypatch, capsys):
    monkeypatch.delenv("TAICHI_ADS_OSM_DIR")  # the build must use the download
    server = serve([(503, {}), "ok"])
    code = main(["scenario", "fetch", "san_diego", "--endpoint", server.endpoint])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "in 2 tries" in captured.out and "built san_diego" in captured.out
    body = server.requests[-1]["body"].decode()
    assert "32.8548" in body and "-117.2052" in body  # the scenario's bbox was asked for
    assert (tmp_path / "cache" / "san_diego_utc.osm").is_file()


def test_spawn_far_from_any_road_is_one_line(tmp_path, shared_osm_dir, capsys):
    err, _ = build_error(
        tmp_path,
        capsys,
        "farspawn",
        f"name: farspawn\nkind: osm\nsource: "
        f"{shared_osm_dir / 'san_diego_utc.osm'}\n"
        "spawn: {lat: 32.9000, lon: -117.1000, heading_deg: 0}\nroute: explore\n",
    )
    assert "spawn" in err


@pytest.mark.slow
def test_export_writes_the_road_surface_and_extruded_buildings(tmp_path, capsys):
    import trimesh

    out = tmp_path / "tampa.glb"
    assert main(["scenario", "export", "tampa", "--out", str(out)]) == 0
    said = capsys.readouterr().out
    scene = trimesh.load(out)
    meshes = list(scene.geometry.values())
    scenario = store.load_scenario("tampa")
    assert len(meshes) > 100  # the road and Tampa Heights' buildings
    assert f"and {len(meshes) - 1} buildings" in said
    assert sum(len(m.faces) for m in meshes) > len(scenario.faces)
    heights = scene.bounds[1, 1] - scene.bounds[0, 1]  # glTF is y-up
    assert heights >= 6.0  # buildings of at least two levels stand above the road


def test_export_says_when_there_are_no_buildings(tmp_path, capsys):
    assert main(["scenario", "export", "san_diego", "--out", str(tmp_path / "sd.glb")]) == 0
    assert "no buildings, the extract has no buildings" in capsys.readouterr().out  # this extract has none
    assert main(["scenario", "export", "town", "--out", str(tmp_path / "town.glb")]) == 0
    assert "no buildings, a hand-drawn scenario has none" in capsys.readouterr().out


def test_the_drivable_classes_are_configurable_per_scenario(tmp_path, shared_osm_dir):
    full = tmp_path / "full.yaml"
    main_roads = tmp_path / "main.yaml"
    source = shared_osm_dir / "tampa_ybor_arterials.osm.gz"
    full.write_text(f"name: full\nkind: osm\nsource: {source}\n")
    main_roads.write_text(f"name: main\nkind: osm\nsource: {source}\nhighway_classes: [primary]\n")
    a, b = store.load_scenario(str(full)), store.load_scenario(str(main_roads))
    assert b.metadata["n_ways"] < a.metadata["n_ways"] and b.metadata["road_km"] < a.metadata["road_km"]
