"""One-way streets (`rules.oneway`): the tags that make a way one-way, the way pieces a scenario
carries, the freezing rule in the kernel against its NumPy reading, and routes that keep to one-way
directions; on small hand-made OSM files, then on the Tampa extract.

Hand-made maps are ways in metres written as OSM XML (node positions from `osm.unproject`, read
back with the same origin, so they come back to within 1 cm: OSM stores 7 decimals of a degree),
so every expected answer can be worked out by hand.
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

import numpy as np
import pytest
import taichi as ti

from taichi_ads.errors import ScenarioError
from taichi_ads.scenario import oneway, store
from taichi_ads.scenario.city import build_city
from taichi_ads.scenario.osm import read_osm, unproject
from taichi_ads.scenario.spawns import SpawnSet, project_on_route
from taichi_ads.sim.rollout import Rollout
from taichi_ads.sim.track import TrackFields
from taichi_ads.ends import WRONG_WAY

from .. import sim_helpers as H
from ..sim.test_rollout import constant_genomes, to_field

LAT0, LON0 = 35.0, -80.0  # where the hand-made maps lie, and their frame's origin [deg]
EAST, WEST, NORTH, SOUTH = 0.0, math.pi, 0.5 * math.pi, -0.5 * math.pi
CM = 0.01  # node positions come back from the file to within this [m]


def write_osm(path, ways) -> None:
    """OSM XML from ways [(tags, [(x, y) m, ...])]; equal points share a node."""
    ids: dict = {}
    nodes, body = [], []
    for n, (tags, pts) in enumerate(ways, start=1):
        refs = []
        for x, y in pts:
            key = (round(x, 3), round(y, 3))
            if key not in ids:
                ids[key] = len(ids) + 1
                lat, lon = unproject(x, y, LAT0, LON0)
                nodes.append(f'  <node id="{ids[key]}" version="1" lat="{float(lat):.9f}" lon="{float(lon):.9f}"/>')
            refs.append(f'    <nd ref="{ids[key]}"/>')
        tag_lines = [f"    <tag k={quoteattr(k)} v={quoteattr(v)}/>" for k, v in tags.items()]
        body.append(f'  <way id="{n}" version="1">\n' + "\n".join(refs + tag_lines) + "\n  </way>")
    path.write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n<osm version="0.6" generator="test">\n'
        + "\n".join(nodes + body)
        + "\n</osm>\n"
    )


def street(name, **tags) -> dict:
    return {"highway": "residential", "name": name, "width": "8", **tags}


def build(tmp_path, ways, via, spawn=("auto",), closed=None):
    """The scenario of hand-made ways with a via route (points in metres)."""
    path = tmp_path / "map.osm"
    write_osm(path, ways)
    roadmap = read_osm(path, origin=(LAT0, LON0))
    route = ("via", via) if closed is None else ("via", via + [via[0]])
    return build_city(roadmap, name="hand-made", route=route, spawn=spawn)


def one_way_street(tmp_path, tags):
    """Main Street from x = 0 to 400 m (nodes drawn west to east) with `tags`, crossed by a two-way
    Cross Street at x = 200; the route runs along Main Street, east (westward for oneway=-1)."""
    ways = [
        (street("Main Street", **tags), [(0, 0), (100, 0), (200, 0), (300, 0), (400, 0)]),
        (street("Cross Street"), [(200, -150), (200, 0), (200, 150)]),
    ]
    via = [(10, 0), (390, 0)]
    return build(tmp_path, ways, via[::-1] if tags.get("oneway") == "-1" else via)


def spawn_set(sc, poses) -> SpawnSet:
    """Start poses [(x, y, heading[, z])] (z default 0: the road nearest it), projected on the route."""
    rows = np.array([[q[0], q[1], q[3] if len(q) > 3 else 0.0, q[2]] for q in poses], dtype=np.float64)
    proj = [project_on_route(sc, q[0], q[1]) for q in poses]
    return SpawnSet(rows, np.array([k for k, _ in proj], np.int32), np.array([s for _, s in proj]))


def drive(sc, poses, rule="freeze", steps=50, accel=0.5):
    """End codes and steps of cars started at the poses, driving straight on for `steps` steps."""
    cfg = H.cfg(rules={"oneway": rule})
    ro = Rollout(cfg, sc, 1, spawns=spawn_set(sc, poses))
    ro.run(to_field(constant_genomes(cfg, 1, steer=0.0, accel=accel)), max_steps=steps)
    ep = ro.episodes()
    return ep["end"][0], ep["steps"][0]


# ---------------------------------------------------------------- tags and pieces


@pytest.mark.parametrize(
    "tags, one",
    [
        ({"oneway": "yes"}, True),
        ({"oneway": "true"}, True),
        ({"oneway": "1"}, True),
        ({"oneway": "-1"}, True),
        ({"junction": "roundabout"}, True),
        ({"oneway": "no"}, False),
        ({"oneway:bus": "yes"}, False),
        ({"oneway:bicycle": "no"}, False),
        ({}, False),
    ],
)
def test_oneway_tags_decide_whether_a_way_carries_one_way_pieces(tmp_path, tags, one):
    sc = one_way_street(tmp_path, tags)
    assert sc.metadata["n_oneway_ways"] == int(one)
    if one:
        assert (sc.way_pieces[:, 7] == 1).sum() > 0
    else:
        assert len(sc.way_pieces) == 0  # a map without one-way ways carries nothing


@pytest.mark.parametrize("tags, direction", [({"oneway": "yes"}, 1.0), ({"oneway": "-1"}, -1.0)])
def test_one_way_pieces_point_the_allowed_way(tmp_path, tags, direction):
    sc = one_way_street(tmp_path, tags)
    p = sc.way_pieces[sc.way_pieces[:, 7] == 1]
    assert np.all(np.abs(p[:, [1, 3]]) < CM)  # all on Main Street (y = 0)
    assert np.all(np.sign(p[:, 2] - p[:, 0]) == direction)  # -1: the nodes run backwards
    assert np.all(np.hypot(p[:, 2] - p[:, 0], p[:, 3] - p[:, 1]) <= oneway.PIECE_M + 1e-9)
    assert np.allclose(p[:, 6], 4.0)  # half the 8 m width


def test_junction_area_is_where_the_cross_streets_band_meets_the_one_way_street(tmp_path):
    sc = one_way_street(tmp_path, {"oneway": "yes"})
    p = sc.way_pieces
    main = np.abs(p[:, 1]) < CM
    junction = main & (p[:, 7] == 0)
    reach = 4.0 + 4.0 + oneway.JUNCTION_MARGIN_M  # cross street's half width + Main Street's + margin
    lo, hi = p[junction][:, [0, 2]].min(), p[junction][:, [0, 2]].max()
    assert 200 - reach - oneway.CLASSIFY_M - CM <= lo <= 200 - reach + CM
    assert 200 + reach - CM <= hi <= 200 + reach + oneway.CLASSIFY_M + CM
    # Cross Street's pieces near Main Street are kept (two-way); its far ends are not
    cross = np.abs(p[:, 0] - 200) < CM
    assert cross.any() and np.all(p[cross, 7] == 0) and np.abs(p[cross][:, [1, 3]]).max() < 30.0


def test_rule_reads_the_piece_under_the_car(tmp_path):
    sc = one_way_street(tmp_path, {"oneway": "yes"})
    p = sc.way_pieces
    cases = [
        ((60, 0), WEST, True),
        ((60, 0), EAST, False),
        ((60, 3.5), WEST, True),  # within the half width
        ((60, 4.5), WEST, False),  # beyond it: off the road
        ((60, 0), NORTH + 0.01, True),
        ((60, 0), NORTH - 0.01, False),  # 90 degrees is the limit
        ((200, 0), WEST, False),
        ((204, 2), WEST, False),  # in the junction area
        ((200, 60), SOUTH, False),
        ((200, 60), NORTH, False),  # the two-way cross street
        ((240, 0), WEST, True),
        ((60, 0, 6.0), WEST, False),
    ]  # a car 6 m up is on another level
    for (x, y, *z), heading, want in cases:
        assert oneway.wrong_way(p, x, y, z[0] if z else 0.0, heading) == want, (x, y, z, heading)


# ---------------------------------------------------------------- the kernel


@ti.data_oriented
class WrongWayProbe:
    def __init__(self, track, n):
        self.track = track
        self.pose = ti.field(ti.f32, shape=(n, 4))  # (n, 4) x, y, z [m], heading [rad]
        self.wrong = ti.field(ti.i32, shape=n)  # (n,) 1 when the rule says wrong way

    @ti.kernel
    def _run(self):
        for r in range(self.wrong.shape[0]):
            self.wrong[r] = ti.cast(
                self.track.wrong_way(self.pose[r, 0], self.pose[r, 1], self.pose[r, 2], self.pose[r, 3]), ti.i32
            )

    def run(self, poses):
        self.pose.from_numpy(poses.astype(np.float32))
        self._run()
        return self.wrong.to_numpy().astype(bool)


def roundabout_map() -> list:
    """A roundabout of radius 30 m about the origin (one closed way, drawn counter-clockwise, tagged
    junction=roundabout only) with four two-way arms, and a one-way bridge (layer 1) over the east arm."""
    ring = [(30 * math.cos(a), 30 * math.sin(a)) for a in np.radians(np.arange(0, 360, 15))]
    ways = [({"highway": "tertiary", "junction": "roundabout", "name": "Circle", "width": "7"}, ring + ring[:1])]
    for k, (x, y) in enumerate([(30, 0), (0, 30), (-30, 0), (0, -30)]):
        ways.append((street(f"Arm {k}"), [(x, y), (5 * x, 5 * y)]))
    ways.append((street("Bridge", oneway="yes", layer="1", bridge="yes"), [(100, -200), (100, 200)]))
    return ways


def test_kernel_agrees_with_the_numpy_rule_on_random_poses(tmp_path):
    sc = build(tmp_path, roundabout_map(), [(140, 0), (0, 140)])
    p = sc.way_pieces
    assert (p[:, 7] == 1).sum() > 10 and (p[:, 4] > 3.0).any()  # the ring and the raised bridge
    rng = np.random.default_rng(7)
    n = 4000
    xy = np.where(
        rng.uniform(0, 1, (n, 1)) < 0.5,
        rng.uniform(-45, 45, (n, 2)),
        np.stack([rng.uniform(90, 110, n), rng.uniform(-60, 60, n)], 1),
    )
    z = rng.choice([0.0, 6.0], n)
    poses = np.stack([xy[:, 0], xy[:, 1], z, rng.uniform(-math.pi, math.pi, n)], 1)
    poses = poses.astype(np.float32).astype(np.float64)  # the kernel's inputs, exactly
    got = WrongWayProbe(TrackFields(sc), n).run(poses)
    want = np.array([oneway.wrong_way(p, *q) for q in poses])
    # points within 1 mm of a decision boundary may round either way in f32
    a, d = p[:, None, 0:2], p[:, None, 2:4] - p[:, None, 0:2]
    q = poses[None, :, :2] - a
    t = np.clip((q * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-12), 0, 1)
    dist = np.linalg.norm(q - t[..., None] * d, axis=-1)  # (n_pieces, n)
    held = (p[:, 4:5] <= poses[None, :, 2]) & (poses[None, :, 2] <= p[:, 5:6])
    near_edge = (held & (np.abs(dist - p[:, 6:7]) < 1e-3)).any(0)
    ds = np.sort(np.where(held & (dist <= p[:, 6:7]), dist, np.inf), axis=0)
    with np.errstate(invalid="ignore"):  # inf - inf where no piece holds the point
        near_tie = np.isfinite(ds[1]) & (ds[1] - ds[0] < 1e-3)
    unit = np.linalg.norm(d[:, 0], axis=1)
    cos = (np.cos(poses[None, :, 3]) * d[..., 0] + np.sin(poses[None, :, 3]) * d[..., 1]) / unit[:, None]
    near_right_angle = (held & (dist <= p[:, 6:7]) & (np.abs(cos) < 1e-4)).any(0)
    clear = ~(near_edge | near_tie | near_right_angle)
    assert clear.sum() > 0.99 * n and want[clear].sum() > 100 and (~want[clear]).sum() > 100
    assert np.array_equal(got[clear], want[clear])


@pytest.mark.slow
def test_wrong_way_freezes_and_the_right_way_does_not(tmp_path):
    sc = one_way_street(tmp_path, {"oneway": "yes"})
    end, steps = drive(sc, [(60, 0, EAST), (60, 0, WEST), (340, 0, WEST)])
    assert end[0] != WRONG_WAY and end[1] == WRONG_WAY and end[2] == WRONG_WAY
    assert steps[1] == 1 and steps[2] == 1  # the first step
    end, _ = drive(sc, [(60, 0, EAST), (60, 0, WEST)], rule="ignore")
    assert not np.any(end == WRONG_WAY)


@pytest.mark.slow
def test_a_minus_one_way_runs_backwards(tmp_path):
    sc = one_way_street(tmp_path, {"oneway": "-1"})  # nodes drawn west to east, traffic westward
    end, _ = drive(sc, [(300, 0, WEST), (300, 0, EAST)])
    assert end[0] != WRONG_WAY and end[1] == WRONG_WAY


@pytest.mark.slow
def test_a_roundabout_without_a_oneway_tag_is_one_way(tmp_path):
    sc = build(tmp_path, roundabout_map(), [(140, 0), (0, 140)])
    a = math.radians(52.5)  # between the east and north arms
    x, y = 30 * math.cos(a), 30 * math.sin(a)
    end, _ = drive(sc, [(x, y, a + NORTH), (x, y, a - NORTH)], steps=5)  # counter-clockwise, clockwise
    assert end[0] != WRONG_WAY and end[1] == WRONG_WAY


@pytest.mark.parametrize("tags", [{"oneway": "no"}, {"oneway:bus": "yes"}, {}])
@pytest.mark.slow
def test_two_way_streets_never_freeze(tmp_path, tags):
    sc = one_way_street(tmp_path, tags)
    end, _ = drive(sc, [(60, 0, EAST), (60, 0, WEST)])
    assert not np.any(end == WRONG_WAY)


@pytest.mark.slow
def test_a_car_crossing_the_junction_area_or_under_a_bridge_does_not_freeze(tmp_path):
    sc = one_way_street(tmp_path, {"oneway": "yes"})
    end, _ = drive(sc, [(200, -60, NORTH), (200, 60, SOUTH), (204, 0, WEST)], steps=100)
    assert not np.any(end == WRONG_WAY)
    sc = build(tmp_path, roundabout_map(), [(140, 0), (0, 140)])
    # on the east arm under the northbound bridge, heading south; then on the bridge itself
    end, _ = drive(sc, [(100, 0, SOUTH), (100, 0, WEST), (100, 100, SOUTH), (100, 100, NORTH)], steps=5)
    assert list(end == WRONG_WAY) == [False, False, True, False]


# ---------------------------------------------------------------- routes and spawns


def block(one_way_side: str, clockwise: bool = False) -> list:
    """A 250 m square block of two-way streets with one side one-way (counter-clockwise round the
    block, or clockwise), and a spur off each corner."""
    c = [(0, 0), (250, 0), (250, 250), (0, 250)]
    names = ["south", "east", "north", "west"]
    ways = []
    for k in range(4):
        one = names[k] == one_way_side
        tags = street(f"{names[k].title()} Street", **({"oneway": "yes"} if one else {}))
        ends = [c[k], c[(k + 1) % 4]]
        ways.append((tags, ends[::-1] if one and clockwise else ends))
    for x, y in c:
        ways.append((street(f"spur {x} {y}"), [(x, y), (x + (80 if x else -80), y + (80 if y else -80))]))
    return ways


def route_is_right_way(sc) -> tuple[int, int]:
    """(route segments driven the wrong way, route segments on one-way pieces) by the NumPy rule."""
    wp = sc.route
    nxt = np.roll(wp, -1, axis=0) if sc.route_closed else wp[1:]
    bad = on = 0
    for a, b in zip(wp[: len(nxt)], nxt):
        m, h = 0.5 * (a + b), math.atan2(b[1] - a[1], b[0] - a[0])
        bad += oneway.wrong_way(sc.way_pieces, m[0], m[1], m[2], h)
        k = oneway.piece_under(sc.way_pieces, m[0], m[1], m[2])
        on += k >= 0 and sc.way_pieces[k, 7] == 1
    return bad, on


@pytest.mark.parametrize("clockwise", [False, True], ids=["counter_clockwise", "clockwise"])
def test_explored_loop_drives_the_one_way_side_its_way(tmp_path, clockwise):
    path = tmp_path / "block.osm"
    write_osm(path, block("south", clockwise))
    sc = store.build_scenario_file(path)
    assert sc.route_closed and sc.route_length_m == pytest.approx(1000.0, rel=0.02)
    bad, on = route_is_right_way(sc)
    assert bad == 0 and on > 10


def test_via_route_against_a_one_way_side_keeps_to_it_and_says_so(tmp_path):
    ways = block("north")  # one-way westward, counter-clockwise round the block
    via = [(125, 250), (0, 125), (125, 0), (250, 125)]  # counter-clockwise
    sc = build(tmp_path, ways, via, closed=True)
    assert route_is_right_way(sc)[0] == 0 and "route_note" not in sc.metadata
    assert sc.route_length_m == pytest.approx(1000.0, rel=0.02)
    # clockwise: eastward on North Street. Keeping to one-way directions, the only way round turns
    # back at the end of a spur (a U-turn on the spot), which the route check refuses, saying where
    with pytest.raises(ScenarioError) as e:
        build(tmp_path, ways, via[::-1], closed=True)
    assert "turn: " in e.value.message and "'spur 250 0'" in e.value.message and e.value.key == "route"
    assert "m along the route" in e.value.message


def test_via_route_that_cannot_keep_to_one_way_names_the_way(tmp_path):
    ways = [(street("Main Street", oneway="yes"), [(0, 0), (100, 0), (200, 0), (300, 0)])]
    with pytest.raises(ScenarioError) as e:
        build(tmp_path, ways, [(250, 0), (50, 0)])
    assert "keeping to one-way directions" in e.value.message and "'Main Street'" in e.value.message
    assert e.value.key == "route"


def test_given_spawn_against_a_one_way_is_an_error_naming_the_way(tmp_path):
    ways = [(street("Main Street", oneway="yes"), [(0, 0), (100, 0), (200, 0), (300, 0)])]
    with pytest.raises(ScenarioError) as e:
        build(tmp_path, ways, [(10, 0), (290, 0)], spawn=(60.0, 0.0, WEST))
    assert "'Main Street'" in e.value.message and e.value.key == "spawn"
    sc = build(tmp_path, ways, [(10, 0), (290, 0)], spawn=(60.0, 0.0, EAST))
    assert sc.spawns[0, 3] == EAST


def test_divided_road_via_points_take_the_carriageway_of_their_direction(tmp_path):
    """Two one-way carriageways 20 m apart (eastbound south, westbound north) joined at both ends;
    via points on the westbound one, listed eastward, snap to the eastbound one."""
    ways = [
        (street("West End"), [(-200, 0), (0, 0)]),
        (street("East End"), [(600, 0), (800, 0)]),
        (street("Avenue", oneway="yes"), [(0, 0), (50, -10), (550, -10), (600, 0)]),
        (street("Avenue", oneway="yes"), [(600, 0), (550, 10), (50, 10), (0, 0)]),
    ]
    sc = build(tmp_path, ways, [(-150, 0), (300, 12), (750, 0)])
    assert route_is_right_way(sc)[0] == 0
    mid = sc.route[np.abs(sc.route[:, 0] - 300) < 20]
    assert len(mid) and np.all(np.abs(mid[:, 1] + 10) < 0.5)  # on the eastbound carriageway


# ---------------------------------------------------------------- Tampa


@pytest.mark.shared
def test_tampa_has_one_way_streets_and_its_route_keeps_to_them(shared_osm_dir):
    roadmap = read_osm(shared_osm_dir / "tampa_heights.osm")
    one = [w for w in roadmap.ways if w.oneway]
    assert len(one) >= 40
    names = {w.name for w in one}
    assert {"North Tampa Street", "North Florida Avenue"} <= names
    sc = store.load_scenario("tampa")
    assert sc.metadata["n_oneway_ways"] >= 40 and (sc.way_pieces[:, 7] == 1).sum() > 500
    bad, on = route_is_right_way(sc)
    assert bad == 0 and on > 60  # south on Tampa Street and north on Florida Avenue, their ways
    assert "route_note" not in sc.metadata
    assert not oneway.wrong_way(sc.way_pieces, *sc.spawns[0])


@pytest.mark.shared
@pytest.mark.slow
def test_tampa_car_against_a_one_way_street_freezes(shared_osm_dir):
    sc = store.load_scenario("tampa")
    assert sc.spawns[0, 3] == pytest.approx(SOUTH, abs=0.1)  # the route starts south on North Tampa Street
    p, wp = sc.way_pieces, sc.route
    k = next(k for k in range(len(wp) - 1) if (j := oneway.piece_under(p, *wp[k])) >= 0 and p[j, 7] == 1)
    assert sc.route_s[k] < 100.0  # still on North Tampa Street, past the junction the spawn is in
    (x, y, z), h = wp[k], math.atan2(wp[k + 1, 1] - wp[k, 1], wp[k + 1, 0] - wp[k, 0])
    end, steps = drive(sc, [(x, y, h, z), (x, y, h + math.pi, z)], steps=25)
    assert end[0] != WRONG_WAY and end[1] == WRONG_WAY and steps[1] == 1
    end, _ = drive(sc, [(x, y, h + math.pi, z)], rule="ignore", steps=25)
    assert end[0] != WRONG_WAY


@pytest.mark.shared
@pytest.mark.parametrize("name", ["tampa_heights.osm", "tampa_ybor_arterials.osm.gz", "san_diego_utc.osm"])
def test_explored_loops_on_extracts_keep_to_one_way_streets(shared_osm_dir, name, tmp_path, monkeypatch):
    monkeypatch.setenv("TAICHI_ADS_CACHE", str(tmp_path / "cache"))
    sc = store.build_scenario_file(shared_osm_dir / name)
    bad, on = route_is_right_way(sc)
    assert bad == 0 and on > 0 and sc.metadata["n_oneway_ways"] > 0
