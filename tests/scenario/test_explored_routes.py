"""Explored routes a car can drive: on every shared extract read as a bare path, and on tiny
hand-made OSM files (a divided road whose only loop is a hairpin, a block loop, a grid of blocks).

Turns and spawn poses are recomputed here from `scenario.route` with plain NumPy: the turn at a
waypoint is the heading change between the chords to the points a span behind and ahead along the
route, for each span in explore.TURN_SPANS_M. The shared tests skip with a reason when the extracts
are absent and fail when TAICHI_ADS_REQUIRE_SHARED=1.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from taichi_ads.errors import ScenarioError
from taichi_ads.scenario import store
from taichi_ads.scenario.explore import MAX_TURN_DEG, TURN_SPANS_M

from ..conftest import osm_dir

EXTRACTS = [
    "tampa_heights.osm",
    "san_diego_utc.osm",
    "austin_downtown.osm",
    "greenville_downtown.osm",
    "tampa_ybor_arterials.osm.gz",
]
MIN_ROUTE_M = 500.0  # an explored route on a real extract is at least this long [m]
SPAWN_HEADING_TOL_DEG = 15.0  # spawn heading vs the route's direction at the spawn [deg]
STRAIGHT_M = 20.0  # the route must run straight this far either side of the spawn [m] ...
STRAIGHT_TOL_DEG = 15.0  # ... every segment there within this of the spawn heading [deg]


@pytest.fixture(autouse=True)
def own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("TAICHI_ADS_CACHE", str(tmp_path / "cache"))


def wrap_deg(a):
    return abs((a + 180.0) % 360.0 - 180.0)


def walk(pts: np.ndarray, cum: np.ndarray, s: float) -> np.ndarray:
    """The point at arc length s along a polyline with cumulative lengths cum."""
    k = min(max(int(np.searchsorted(cum, s, side="right")) - 1, 0), len(pts) - 2)
    f = (s - cum[k]) / max(cum[k + 1] - cum[k], 1e-12)
    return pts[k] + f * (pts[k + 1] - pts[k])


def waypoint_turns(route: np.ndarray, closed: bool, span: float) -> list[float]:
    """Heading change at each waypoint between the chords span behind and span ahead [deg]; an open
    route's waypoints within span of an end are left out."""
    wp = route[:, :2]
    pts = np.vstack([wp, wp[:1]]) if closed else wp
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    total = cum[-1]
    out = []
    for k, p in enumerate(wp):
        s = cum[k]
        if closed:
            a, b = walk(pts, cum, (s - span) % total), walk(pts, cum, (s + span) % total)
        elif s < span or s > total - span:
            continue
        else:
            a, b = walk(pts, cum, s - span), walk(pts, cum, s + span)
        h_in = math.degrees(math.atan2(p[1] - a[1], p[0] - a[0]))
        h_out = math.degrees(math.atan2(b[1] - p[1], b[0] - p[0]))
        out.append(wrap_deg(h_out - h_in))
    return out


def sharpest_turn(sc) -> float:
    return max(max(waypoint_turns(sc.route, sc.route_closed, span), default=0.0) for span in TURN_SPANS_M)


def spawn_pose_errors(sc) -> tuple[float, float]:
    """(spawn heading vs the route direction at the spawn, worst segment within STRAIGHT_M of it vs
    the spawn heading) [deg]."""
    wp = sc.route[:, :2]
    x, y, _, heading = sc.spawns[0]
    k = int(np.argmin(np.hypot(wp[:, 0] - x, wp[:, 1] - y)))
    seg = np.roll(wp, -1, axis=0) - wp if sc.route_closed else np.diff(wp, axis=0)
    seg_heading = np.degrees(np.arctan2(seg[:, 1], seg[:, 0]))
    h = math.degrees(heading)
    here = seg_heading[min(k, len(seg) - 1)]
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
    mid = 0.5 * (cum[:-1] + cum[1:])
    d = np.abs(mid - cum[k])
    if sc.route_closed:
        d = np.minimum(d, cum[-1] - d)
    bend = max(wrap_deg(seg_heading[j] - h) for j in np.flatnonzero(d <= STRAIGHT_M))
    return wrap_deg(h - here), bend


# ---------------------------------------------------------------- every shared extract


@pytest.fixture(scope="module")
def built():
    """Each shared extract built once as a bare-path scenario (explored route, auto spawn)."""
    folder = osm_dir()
    return {name: store.build_scenario_file(folder / name) for name in EXTRACTS}


@pytest.mark.shared
@pytest.mark.parametrize("name", EXTRACTS)
def test_explored_route_is_long_and_has_no_turn_sharper_than_the_bound(built, name):
    sc = built[name]
    assert sc.route_length_m >= MIN_ROUTE_M, (name, sc.route_length_m, sc.metadata.get("route_note"))
    assert sharpest_turn(sc) <= MAX_TURN_DEG, name


@pytest.mark.shared
@pytest.mark.parametrize("name", EXTRACTS)
def test_auto_spawn_heads_along_the_route_on_a_straight_stretch(built, name):
    heading_err, bend = spawn_pose_errors(built[name])
    assert heading_err <= SPAWN_HEADING_TOL_DEG, (name, heading_err)
    assert bend <= STRAIGHT_TOL_DEG, (name, bend)


# ---------------------------------------------------------------- hand-made OSM files

LAT0, LON0 = 35.0, -80.0  # where the hand-made maps lie [deg]
M_PER_DEG = 111_320.0  # metres per degree of latitude (and of longitude at the equator)


def write_osm(path, ways) -> None:
    """An OSM XML file from ways [(highway, oneway, [(x, y) m, ...])]; equal points share a node."""
    ids: dict = {}
    nodes, body = [], []
    for n, (highway, oneway, pts) in enumerate(ways, start=1):
        refs = []
        for x, y in pts:
            key = (round(x, 3), round(y, 3))
            if key not in ids:
                ids[key] = len(ids) + 1
                lat = LAT0 + y / M_PER_DEG
                lon = LON0 + x / (M_PER_DEG * math.cos(math.radians(LAT0)))
                nodes.append(f'  <node id="{ids[key]}" version="1" lat="{lat:.8f}" lon="{lon:.8f}"/>')
            refs.append(f'    <nd ref="{ids[key]}"/>')
        tags = [f'    <tag k="highway" v="{highway}"/>'] + (['    <tag k="oneway" v="yes"/>'] if oneway else [])
        body.append(f'  <way id="{n}" version="1">\n' + "\n".join(refs + tags) + "\n  </way>")
    path.write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n<osm version="0.6" generator="test">\n'
        + "\n".join(nodes + body)
        + "\n</osm>\n"
    )


def divided_road(crossover: bool) -> list:
    """A primary road that splits into two one-way carriageways 16 m apart for 600 m and joins again:
    the loop out along one and back along the other turns by 165 degrees at each end (and by 180
    through the optional median crossover, 16 m long, in the middle)."""
    ways = [
        ("primary", False, [(-300, 0), (-60, 0)]),
        ("primary", True, [(-60, 0), (0, -8), (300, -8), (600, -8), (660, 0)]),
        ("primary", True, [(660, 0), (600, 8), (300, 8), (0, 8), (-60, 0)]),
        ("primary", False, [(660, 0), (900, 0)]),
    ]
    if crossover:
        ways.append(("service", False, [(300, -8), (300, 8)]))
    return ways


def grid(n_blocks: int, block_m: float, highway="secondary") -> list:
    """(n_blocks + 1)^2 junctions block_m apart, one way per block edge."""
    ways = []
    for i in range(n_blocks + 1):
        for j in range(n_blocks):
            ways.append((highway, False, [(i * block_m, j * block_m), (i * block_m, (j + 1) * block_m)]))
            ways.append((highway, False, [(j * block_m, i * block_m), ((j + 1) * block_m, i * block_m)]))
    return ways


@pytest.mark.parametrize("crossover", [False, True], ids=["hairpins", "median_crossover"])
def test_divided_road_hairpin_loop_is_not_chosen_and_the_note_says_so(tmp_path, crossover):
    path = tmp_path / "divided.osm"
    write_osm(path, divided_road(crossover))
    sc = store.build_scenario_file(path)
    y = sc.route[:, 1]
    both = bool(np.any(np.abs(y + 8) < 1.0) and np.any(np.abs(y - 8) < 1.0))
    assert not both, "the route drives both carriageways: out and back with a U-turn"
    assert sharpest_turn(sc) <= MAX_TURN_DEG
    note = sc.metadata.get("route_note", "")
    assert "no drivable loop" in note and f"{sc.route_length_m:.0f} m" in note, note
    assert not sc.route_closed and sc.route_length_m > 1000.0  # approach, one carriageway, exit


def test_a_one_km_block_loop_is_chosen_with_no_note(tmp_path):
    """A 250 m square block with a spur out of each corner."""
    ways = [("secondary", False, [(0, 0), (250, 0), (250, 250), (0, 250), (0, 0)][k : k + 2]) for k in range(4)]
    ways += [
        ("residential", False, [(0, 0), (-80, -80)]),
        ("residential", False, [(250, 0), (330, -80)]),
        ("residential", False, [(250, 250), (330, 330)]),
        ("residential", False, [(0, 250), (-80, 330)]),
    ]
    path = tmp_path / "block.osm"
    write_osm(path, ways)
    sc = store.build_scenario_file(path)
    assert sc.route_closed and sc.route_length_m == pytest.approx(1000.0, rel=0.02)
    assert "route_note" not in sc.metadata
    assert sharpest_turn(sc) <= MAX_TURN_DEG
    heading_err, bend = spawn_pose_errors(sc)
    assert heading_err <= SPAWN_HEADING_TOL_DEG and bend <= STRAIGHT_TOL_DEG  # not in a corner


@pytest.mark.parametrize("length_m", [500, 1000, 2000])
def test_route_length_m_chooses_the_loop_length(tmp_path, length_m):
    """A 4 x 4 grid of 125 m blocks holds loops of 500 m (one block) up to 2000 m (the rim)."""
    write_osm(tmp_path / "grid.osm", grid(4, 125.0))
    spec = tmp_path / "grid.yaml"
    spec.write_text(f"name: grid\nkind: osm\nsource: grid.osm\nroute: {{length_m: {length_m}}}\n")
    sc = store.load_scenario(str(spec))
    assert sc.route_closed and sc.route_length_m == pytest.approx(length_m, rel=0.1)
    assert sharpest_turn(sc) <= MAX_TURN_DEG and "route_note" not in sc.metadata


def test_a_bare_grid_gets_the_default_length(tmp_path):
    write_osm(tmp_path / "grid.osm", grid(4, 125.0))
    sc = store.build_scenario_file(tmp_path / "grid.osm")
    assert sc.route_closed and sc.route_length_m == pytest.approx(1000.0, rel=0.1)


@pytest.mark.parametrize(
    "route, why",
    [
        ("{length_m: 50}", "from 200 to 5000"),
        ("{length_m: 90000}", "from 200 to 5000"),
        ("{length_m: far}", "from 200 to 5000"),
        ("{length_m: true}", "from 200 to 5000"),
        ("{length_m: 1000, via: [[35.0, -80.0], [35.001, -80.0]]}", "via route"),
    ],
)
def test_bad_route_length_names_the_file_and_the_key(tmp_path, route, why):
    write_osm(tmp_path / "grid.osm", grid(1, 100.0))
    spec = tmp_path / "bad.yaml"
    spec.write_text(f"name: bad\nkind: osm\nsource: grid.osm\nroute: {route}\n")
    with pytest.raises(ScenarioError) as err:
        store.load_scenario(str(spec))
    assert err.value.file == str(spec) and err.value.key == "route.length_m" and why in err.value.message


def test_unknown_route_key_is_named(tmp_path):
    write_osm(tmp_path / "grid.osm", grid(1, 100.0))
    spec = tmp_path / "bad.yaml"
    spec.write_text("name: bad\nkind: osm\nsource: grid.osm\nroute: {lenght_m: 1000}\n")
    with pytest.raises(ScenarioError) as err:
        store.load_scenario(str(spec))
    assert err.value.key == "route.lenght_m" and "length_m" in err.value.message


def test_out_and_back_spurs_are_dropped_from_a_node_path():
    from taichi_ads.scenario.routing import drop_spurs

    assert drop_spurs([0, 1, 2, 1, 3], closed=False) == [0, 1, 3]
    assert drop_spurs([0, 1, 2, 3, 4, 3, 2, 5], closed=False) == [0, 1, 2, 5]  # a longer spur folds away
    assert drop_spurs(["v0", 1, 2, 3, 2, 4, 5, "v0"], closed=True) == ["v0", 1, 2, 4, 5, "v0"]
    assert drop_spurs([5, "v", 5, 6, 7, 8, 5], closed=True) == [5, 6, 7, 8, 5]
    assert drop_spurs(["v", 1, 2, 3, 1, "v"], closed=True) == [1, 2, 3, 1]  # the start was the tip: its base
    assert drop_spurs([0, 1, 0], closed=False) == [0, 1, 0]  # too short to reduce


@pytest.mark.shared
@pytest.mark.parametrize("name", ["tampa", "san_diego"])
def test_shipped_city_routes_have_no_u_turn(name, shared_osm_dir):
    from taichi_ads.scenario.store import load_scenario

    sc = load_scenario(name)
    assert sharpest_turn(sc) <= MAX_TURN_DEG
